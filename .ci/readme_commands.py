"""Print one of the README Quickstart's two commands: `main` (first) or `test` (second)."""
import pathlib
import re
import sys


def quickstart_commands(readme_text):
    section = re.split(r"^## ", readme_text, flags=re.M)
    quick = next(s for s in section if s.lower().startswith("quickstart"))
    blocks = re.findall(r"```[^\n]*\n(.*?)```", quick, flags=re.S)
    return [line.strip() for b in blocks for line in b.splitlines() if line.strip()]


if __name__ == "__main__":
    text = pathlib.Path(__file__).resolve().parent.parent.joinpath("README.md").read_text()
    cmds = quickstart_commands(text)
    if len(cmds) != 2:
        sys.exit(f"README Quickstart must hold exactly two commands, found {len(cmds)}")
    print(cmds[0] if sys.argv[1:] == ["main"] else cmds[1])
