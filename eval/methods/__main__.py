"""The methods the registry knows: each with what it answers, its tags and what it loads.

python -m eval.methods                             # every method, shipped and installed plug-ins
python -m eval.methods --tag objnav --exclude llm  # names only: the ObjNav table's methods that need no server
"""

from __future__ import annotations

import argparse
import sys

from eval.methods.registry import TABLE_TAGS, PluginError, entry, method_names

TAGS = (*TABLE_TAGS, "llm", "oracle", "trained")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m eval.methods", description=__doc__.split("\n")[0])
    parser.add_argument("--tag", choices=TAGS, help="print the names of the methods with this tag, one a line")
    parser.add_argument("--exclude", choices=TAGS, action="append", default=[], help="leave out this tag (repeatable)")
    args = parser.parse_args(argv)
    excluded = {name for tag in args.exclude for name in method_names(tag=tag)}
    names = [name for name in method_names(tag=args.tag) if name not in excluded]
    if args.tag is not None:
        print("\n".join(names))
        return 0
    for name in names:
        try:
            found = entry(name)
        except PluginError as exc:
            print(f"{name:18} {exc}")
            continue
        kinds = ", ".join(sorted(found.kinds)) or "(known once built)"
        tags = ", ".join(sorted(found.tags)) or found.source
        print(f"{name:18} answers {kinds}; {tags}" + (f"; loads {found.loads}" if found.loads else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
