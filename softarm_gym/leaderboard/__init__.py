"""The learning benchmark: cells (:mod:`.protocol`), scoring (:mod:`.scoring`), rliable aggregation
(:mod:`.aggregate`), the written leaderboard (:mod:`.report`) and the command (:mod:`.command`).
Needs the ``bench`` extra."""
