"""The ``exo`` verbs: one module per verb, or per small family of verbs that share their code.

Each module has ``add_parsers(sub)``, which adds its verb(s) to the ``exo`` subparsers object ``sub`` with
the function that runs the verb as the parser's ``func`` default (``cmd_<verb>(args) -> exit status``).
:data:`exo_cli.main.VERBS` lists every verb with its module and help line, and
:func:`exo_cli.main.build_parser` imports a module only when one of its verbs is chosen (``exo --help`` lists
the verbs from the table): a new verb goes into that table too.
"""
