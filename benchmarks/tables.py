"""The results tables of README.md and docs/results.md, rendered from benchmarks/results/*.json (no numbers
typed by hand):
`eval.results.readme_tables`, where the generated blocks and what each holds are described.

    python benchmarks/tables.py                 # print every table
    python benchmarks/tables.py --readme        # write them into the generated blocks of README.md and docs/results.md
    python benchmarks/tables.py --readme --check   # exit 1 if a block differs from the result files
"""

import sys

from eval.results.readme_tables import main

if __name__ == "__main__":
    sys.exit(main())
