"""The `vitagloc` command: one subcommand per module in vitagloc.commands."""
def main() -> int:
    print("hi")
    return 0
