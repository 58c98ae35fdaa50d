"""The README's results tables, rendered from benchmarks/results/*.json (no numbers typed by hand):
`eval.core.readme_tables`, where the generated blocks and what each holds are described.

    python benchmarks/tables.py                 # print every table
    python benchmarks/tables.py --readme        # write them into README.md's generated blocks
    python benchmarks/tables.py --readme --check   # exit 1 if README.md differs from the result files
"""

import sys

from eval.core.readme_tables import main

if __name__ == "__main__":
    sys.exit(main())
