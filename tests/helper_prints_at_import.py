"""An actor module that prints while it is imported and on every call (test_cli.py)."""

print("imported, says hello")


def actor(sensors):
    print("called, says hello")
    return [0.6, 0.0]
