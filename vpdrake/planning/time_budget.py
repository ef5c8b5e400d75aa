"""The seconds each planning stage may take, all derived from one `--time-limit S` (docs/planning.md).

Made once where a plan is asked for (the CLI, a batch file, a library call) and passed down, so that no
stage keeps a default or a cap of its own.
"""

from __future__ import annotations

from dataclasses import dataclass

DEFAULT_TIME_LIMIT_S = 10.0


@dataclass(frozen=True)
class TimeBudget:
    """`limit_s` (the CLI's --time-limit) and the share of it each stage gets.

    cover: each cover search (greedy, then the MIP) may take `limit_s`; of what is left of that, the swap
    polish of its start takes `polish_share`. refine: the views around a plan not proven optimal stop
    past `refine_share` x `limit_s`, each round's cover search taking `refine_search_share` x `limit_s`.
    ordering: the first tour search takes `ordering_share` x `limit_s`, the re-orderings as much again in
    all. connect: motion planning of the moves that collide straight stops after `connect_s`, however
    large `limit_s` (a part the arm barely reaches makes move after move a failed search).
    """

    limit_s: float = DEFAULT_TIME_LIMIT_S
    polish_share: float = 1 / 3
    refine_share: float = 2.0
    refine_search_share: float = 0.1
    ordering_share: float = 0.5
    connect_s: float = 120.0

    def __post_init__(self) -> None:
        if not self.limit_s > 0:
            raise ValueError(f"the time limit must be positive seconds, got {self.limit_s}")

    @property
    def cover_s(self) -> float:
        """Seconds for each cover search (a planning pass)."""
        return self.limit_s

    @property
    def refine_s(self) -> float:
        """Seconds for all rounds of views around a plan together."""
        return self.refine_share * self.limit_s

    @property
    def refine_search_s(self) -> float:
        """Seconds for each refinement round's cover search."""
        return self.refine_search_share * self.limit_s

    @property
    def polish_s(self) -> float:
        """Seconds for each swap polish around a refinement round."""
        return self.polish_share * self.limit_s

    @property
    def ordering_s(self) -> float:
        """Seconds for the first ordering of the views (the re-orderings share as much again)."""
        return self.ordering_share * self.limit_s

    def describe(self) -> str:
        """What each stage gets, in words, for --help and the docs."""
        return (f"each planning pass S (the swap polish of its start {self.polish_share:.2g} of what is left), the "
                f"views around a plan not proven optimal {self.refine_share:g} x S in all, the ordering "
                f"{self.ordering_share:g} x S and as much again to re-order, motion planning at most "
                f"{self.connect_s:g} s")
