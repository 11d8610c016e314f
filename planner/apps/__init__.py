"""Applications: the local formation demo (:mod:`.swarm`), the ground-station preview
(:mod:`.preview`), pictures (:mod:`.plots`), the paper's experiments (:mod:`.experiments`)."""
