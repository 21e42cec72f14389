"""An actor module that calls sys.exit(3) while it is imported (tests/test_actors.py, test_cli.py)."""

raise SystemExit(3)


def actor(sensors):  # never reached
    return [0.0, 0.0]
