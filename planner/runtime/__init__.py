"""Runtimes of the core: the onboard node (:mod:`.node`), the in-process simulation
(:mod:`.simulate`) and the round rules they share (:mod:`.rounds`), the ground-station
observer (:mod:`.groundstation`)."""
