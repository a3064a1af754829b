# An alias inside its own anchor is a cycle: the loader recursed until the stack overflowed
# (SIGSEGV in scl validate). Found by fuzz_config (the original find: crash-1c67501b...).
a: &a [*a]
