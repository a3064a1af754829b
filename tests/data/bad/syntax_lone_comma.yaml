# expect: YAML syntax error: unexpected ','
,
