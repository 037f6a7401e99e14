"""The USD edge: authoring and reading the shot contract of DESIGN §4.

Importing this package registers walkcap's USD schemas first (`schemas.usd`), so every stage
opened through it knows WalkcapShotAPI and WalkcapGaitAPI.
"""

import schemas.usd  # noqa: F401  (registers the codeless API schemas before any stage opens)
