"""Settings of the LADRC-MPC: the ``controller.ladrc`` and ``controller.mpc`` sections."""

from __future__ import annotations

from dataclasses import dataclass

from fwa_mj.schema import choice, flag, integer, num, section, vec


@dataclass(frozen=True)
class LadrcConfig:
    """Second-order LADRC per position channel (article §3.1, docs/design.md §4)."""

    w0_radps: float = num(60.0, "observer bandwidth w0 (Table 2)", "rad/s", lo=0, lo_open=True)
    wc_ratio: float = num(0.25, "controller bandwidth wc = wc_ratio * w0 (article §3.1.1)",
                          lo=0, lo_open=True)
    b0: float = num(1.0, "input gain b0 of y'' = f + b0 U", lo=0, lo_open=True)
    td_r_mps2: float | None = num(None, "TD speed factor r; null derives it from the force "
                                  "limits (half the authority left after gravity)", "m/s^2",
                                  lo=0, lo_open=True, nullable=True)
    td_h_s: float | None = num(None, "TD filter factor h; null means the control period", "s",
                               lo=0, lo_open=True, nullable=True)
    discretization: str = choice("euler", "LESO discretisation", ("euler", "zoh"))
    force_mapping: str = choice("exact", "U -> F_B mapping: exact inverse or corrected "
                                "article Eq. 14", ("exact", "small_angle"))


@dataclass(frozen=True)
class MpcConfig:
    """Δu-augmented condensed MPC for attitude (article §3.2, docs/design.md §6)."""

    Np: int = integer(50, "prediction horizon (Table 2 swaps Np and N: see README)", lo=1,
                      hi=500)
    Nc: int = integer(10, "control horizon, <= Np", lo=1, hi=500)
    Q: tuple[float, float, float] = vec((10.0, 10.0, 10.0), "output weights (Table 2)", lo=0)
    R: tuple[float, float, float] = vec((10.0, 10.0, 10.0), "input-increment weights", lo=0,
                                        lo_open=True)
    S: tuple[float, float, float] = vec((20.0, 20.0, 20.0), "terminal output weights", lo=0)
    du_max_Nm: tuple[float, float, float] = vec((0.1, 0.1, 0.1), "|du| limit per step", "N m",
                                                lo=0, lo_open=True)
    terminal_constraint: bool = flag(False, "impose y(t+Nc+1) = y_ref (article Eq. 28)")
    discretization: str = choice("euler", "Ad = I + A ts (article Eq. 22) or exact ZOH",
                                 ("euler", "zoh"))
    linearize_about: str = choice(
        "reference", "operating point of Eq. 20: the reference's Euler rates (article: "
        "'expand near the expected value') or the measured ones", ("reference", "state"))
    preview: bool = flag(True, "predict the reference over the horizon from its rates "
                         "(y_d(t+j|t) of Eq. 27); false holds it constant")
    relinearize_radps: float = num(0.02, "re-linearise (and refactor the QP) when the body "
                                   "rates moved this far from the last linearisation point; "
                                   "0 re-linearises every step", "rad/s", lo=0)
    eps_abs: float = num(1e-5, "OSQP absolute tolerance (docs/design.md §11: <= 1e-5 for "
                         "accurate moves)", lo=0, lo_open=True, hi=1)
    eps_rel: float = num(1e-5, "OSQP relative tolerance", lo=0, hi=1)
    max_iter: int = integer(4000, "OSQP iteration limit", lo=1, hi=10**7)
    max_failures: int = integer(20, "consecutive QP failures that end the run as diverged",
                                lo=1, hi=10**6)
    solver: str = choice("osqp", "QP solver: osqp (sparse ADMM, the article's choice) or daqp "
                         "(dense dual active-set, exact, several times faster here; needs "
                         "fwa-mj[fast])", ("osqp", "daqp"))

    def check(self) -> list[tuple[str, str]]:
        if self.Nc > self.Np:
            return [("Nc", f"expected Nc <= Np = {self.Np}, got {self.Nc} (the control horizon "
                           "cannot exceed the prediction horizon; article Table 2 prints the two "
                           "swapped)")]
        return []


@dataclass(frozen=True)
class LadrcMpcSettings:
    """The keys the LADRC-MPC owns under ``controller:``."""

    ladrc: LadrcConfig = section(LadrcConfig, "LADRC position loop")
    mpc: MpcConfig = section(MpcConfig, "MPC attitude loop")
