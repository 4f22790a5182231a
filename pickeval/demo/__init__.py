"""The main job as a library function (``pickeval demo`` prints it)::

    from pickeval.demo import demo

    result = demo("demo-out")           # simulate, ingest, features, split, train, evaluate, report
    result.verdict.line()               # the shallow model against the picker, in words
    result.to_arrow()                   # every trained model's verdict, as a table
    demo("demo-quick", quick=True)      # the same path on a few hundred scenes

The full run's size is planned before it runs from the information audit's measurement
(`pickeval.demo.plan`), never tuned until a model wins.
"""

from pickeval.demo.plan import AUDIT, FULL, QUICK, AuditReference, DemoPlan, PlannedPower
from pickeval.demo.run import DEMO_MODELS, STEPS, DemoModel, DemoResult, DemoStep, TrainedModel, demo, plan_of
from pickeval.demo.verdict import Verdict

__all__ = [
    "AUDIT",
    "DEMO_MODELS",
    "FULL",
    "QUICK",
    "STEPS",
    "AuditReference",
    "DemoModel",
    "DemoPlan",
    "DemoResult",
    "DemoStep",
    "PlannedPower",
    "TrainedModel",
    "Verdict",
    "demo",
    "plan_of",
]
