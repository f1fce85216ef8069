"""CI: the README's two install commands, in both orders, each in a fresh virtual
environment, must leave exactly one OCP distribution with cadquery and build123d
importable (issue 13 item 8: `cadquery-ocp-novtk` from build123d over `cadquery-ocp`
broke `import cadquery`).

The commands are read from the README's first two ```bash blocks; the `apt-get` part and
the test run are left out (the main CI step runs the tests), the first command's main
job is run as written.  After each command: one `cadquery-ocp*` distribution, and
cadquery, build123d and OCP's VTK bindings import.
Usage: python3 .ci/check_install.py [--order 12|21 ...]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROBE = (
    "import importlib.metadata as m, cadquery, build123d;"
    "from OCP.IVtkOCC import IVtkOCC_Shape;"
    "d=[x.metadata['Name'] for x in m.distributions()"
    " if x.metadata['Name'].lower().replace('_','-').startswith('cadquery-ocp')"
    " and 'proxy' not in x.metadata['Name'].lower() and 'stubs' not in x.metadata['Name']];"
    "print('OCP distributions:', d); assert len(d) == 1, d"
)


def readme_commands() -> list[str]:
    blocks = re.findall(r"```bash\n(.*?)\n```", (ROOT / "README.md").read_text(), re.S)
    if len(blocks) < 2:
        sys.exit("README: the two install commands are not its first two bash blocks")
    first, second = blocks[0].strip(), blocks[1].strip()
    second = " && ".join(p for p in second.split(" && ")
                         if not p.startswith(("apt-get", "python3 -m pytest")))
    return [first, second]


def run_in_venv(commands: list[str]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        venv = Path(tmp) / "venv"
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        env = dict(os.environ, PATH=f"{venv / 'bin'}:{os.environ['PATH']}",
                   VIRTUAL_ENV=str(venv), PIP_DISABLE_PIP_VERSION_CHECK="1")
        env.pop("PYTHONPATH", None)
        work = Path(tmp) / "work"
        work.mkdir()
        for cmd in commands:
            print("+", cmd, flush=True)
            # the commands are run in a copy of the README's directory (outputs go there)
            subprocess.run(["bash", "-euo", "pipefail", "-c", f"cd {ROOT} && {cmd}"],
                           check=True, env=env)
            # after each command (alone, and after the other one)
            subprocess.run(["python3", "-c", PROBE], check=True, env=env, cwd=work)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--order", action="append", choices=["1", "2", "12", "21"])
    orders = ap.parse_args().order or ["12", "21"]
    cmds = readme_commands()
    for order in orders:
        print(f"== README commands in order {'-'.join(order)}", flush=True)
        run_in_venv([cmds[int(k) - 1] for k in order])
    print("install check: ok")


if __name__ == "__main__":
    main()
