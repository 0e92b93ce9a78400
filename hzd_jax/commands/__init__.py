"""Subcommand groups of `hzd`. Each module defines register(subparsers) and adds its
parsers with set_defaults(func=...); a func returns the exit code. Use
hzd_jax.commands._output.emit(summary, args.json, human) so that --json prints the summary last.
Modules are discovered automatically (no edit of cli.py needed)."""
