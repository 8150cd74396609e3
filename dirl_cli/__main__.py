from dirl_cli.cli import main

main()
