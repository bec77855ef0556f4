"""The `balance` commands, one module per command or group, each adding its parser(s) to the subcommands and
holding what they run; common.py holds what they share. engine/cli.py assembles them."""
