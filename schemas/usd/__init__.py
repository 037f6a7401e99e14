"""walkcap's codeless USD API schemas (WalkcapShotAPI, WalkcapGaitAPI), registered on import.

`schema.usda` is the source; `generatedSchema.usda` and `plugInfo.json` are generated from it by
usd-core's own usdGenSchema (`python -m schemas.gen_usd_schema`) and committed. Importing this
module registers the plugin with USD's plugin registry, which must happen before any stage
that uses the schemas is opened; `pipeline.usd` imports it first thing.
"""

from __future__ import annotations

from pathlib import Path

from pxr import Plug, Usd

SCHEMA_DIR = Path(__file__).resolve().parent
SHOT_API = "WalkcapShotAPI"
GAIT_API = "WalkcapGaitAPI"


def register() -> None:
    """Register the plugin (idempotent) and check that USD now knows both schemas."""
    Plug.Registry().RegisterPlugins(str(SCHEMA_DIR))
    reg = Usd.SchemaRegistry()
    for name in (SHOT_API, GAIT_API):
        if reg.FindAppliedAPIPrimDefinition(name) is None:
            raise RuntimeError(
                f"USD did not register the {name} schema from {SCHEMA_DIR}; "
                "regenerate it with `python -m schemas.gen_usd_schema`"
            )


register()
