# expect: (top level): expected a mapping, got null
