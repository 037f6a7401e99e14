"""The model layer (`layers/model.usda`): the knowledge database as USD, written before any stage.

It holds what no stage measures: /Shot (kind assembly), the walker's SkelRoot, the Skeleton
(topology, rest and bind pose) and the 12 part meshes of the body model at the capture's
assumed walker height. Stages add the camera, background, animation and textures over it.
"""

from __future__ import annotations

from pipeline.runner import StageContext, StageOutcome, StageSpec
from pipeline.usd.stage import define_shot_root
from pipeline.usd.walker import author_walker_model
from schemas.body import Body

MODEL_VERSION = 1


def run_model(ctx: StageContext) -> StageOutcome:
    define_shot_root(ctx.stage)
    author_walker_model(ctx.stage, Body(ctx.capture.walker_height_m))
    return StageOutcome()


MODEL_SPEC = StageSpec(name="model", version=MODEL_VERSION, run=run_model, config_key=None)
