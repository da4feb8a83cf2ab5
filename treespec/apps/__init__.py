"""Applications on compiled policies: rollouts (:mod:`.rollout`), their metrics
(:mod:`.metrics`), evaluation against demonstrations (:mod:`.evaluate`), scene
checks (:mod:`.scene`), the demonstrator and the benchmark tasks
(:mod:`.demonstrator`, :mod:`.tasks`), selection on rollouts (:mod:`.select`),
LASA (:mod:`.lasa`), and figures (:mod:`.plots`, :mod:`.view`, :mod:`.figures`,
:mod:`.demo`)."""
