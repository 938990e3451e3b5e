"""Pictures of iterations for people: contact sheets (PNG), the review preview, terminal display.

Matplotlib runs on the Agg backend only (no display needed); drawing functions take a record and an
`Axes` and know nothing of the catalog or the CLI.
"""

import matplotlib

matplotlib.use("Agg", force=True)
