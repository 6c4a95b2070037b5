"""The ``remp-robot`` command line: one module per verb, thin (parse, call, print)."""
