"""Loops wired from blocks, and the wrappers that add status and metrics to any loop."""

from mfacjax.loops.channel import Channel, ChannelInputs, ChannelOutputs, ChannelParams, ChannelState
from mfacjax.loops.decentralized import DecentralizedInputs, DecentralizedLoop, DecentralizedOutputs
from mfacjax.loops.mimo import (
    MIMOLoop,
    MIMOLoopInputs,
    MIMOLoopOutputs,
    MIMOLoopParams,
    MIMOLoopState,
    decentralized_mimo,
    mimo,
)
from mfacjax.loops.siso import FeedforwardLearner, SISOInputs, SISOLoop, SISOOutputs, SISOParams, SISOState, siso
from mfacjax.loops.wrappers import (
    Guard,
    GuardState,
    LostTracking,
    Metrics,
    MetricsState,
    TruncateGradient,
    TruncateState,
    select,
    truncate_gradients,
)

__all__ = [
    "Channel",
    "ChannelInputs",
    "DecentralizedInputs",
    "DecentralizedLoop",
    "DecentralizedOutputs",
    "ChannelOutputs",
    "ChannelParams",
    "ChannelState",
    "FeedforwardLearner",
    "Guard",
    "GuardState",
    "LostTracking",
    "Metrics",
    "MetricsState",
    "SISOInputs",
    "SISOLoop",
    "SISOOutputs",
    "SISOParams",
    "SISOState",
    "TruncateGradient",
    "TruncateState",
    "select",
    "siso",
    "truncate_gradients",
    "MIMOLoop",
    "MIMOLoopInputs",
    "MIMOLoopOutputs",
    "MIMOLoopParams",
    "MIMOLoopState",
    "decentralized_mimo",
    "mimo",
]
