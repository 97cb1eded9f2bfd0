"""`python -m uwmarl_cli` is the `uwmarl` command."""

from uwmarl_cli.cli import main

main()
