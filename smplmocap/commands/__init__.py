"""One module per ``smplmocap`` subcommand: ``add_arguments(parser)`` and ``run(args) -> int``."""
