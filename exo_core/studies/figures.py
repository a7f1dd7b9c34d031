"""The paper's figures (Figs. 5, 7-12) drawn from the solver's results with matplotlib (Agg).

* fig5_psi.png: the COP progression psi(t/T) (eq. 16);
* fig7_stick_alone.png, fig8_stick_exo.png: stick figures of the step at L = 0.5 m, T = 0.45 s
  (stance leg solid, swing leg dashed, trunk, feet as short horizontal segments on the sole line);
* fig9_ground_reaction.png: r_x and r_y over the step, biped alone dashed, with exoskeleton solid;
* fig10_Wss.png, fig11_Wds.png, fig12_W.png: energies along the sweeps of §5.2 (a: vs T at
  L = 0.5 m, b: vs L at T = 0.45 s); points where the solver failed are marked 'x' on the axis.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from exo_core.dynamics.single_support import psi
from exo_core.gait.solver import Comparison, GaitResult, GaitSpec, SolverOptions, compare
from exo_core.model.biped import Biped
from exo_core.model.params import ModelParams
from exo_core.studies.study import SweepPoint, run_sweep

STYLE = {"alone": dict(color="tab:blue", linestyle="--", label="biped alone"),
         "exo": dict(color="tab:red", linestyle="-", label="biped with exoskeleton")}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=120)
    _pyplot().close(fig)
    return path


def fig_psi(path: Path) -> Path:
    """Fig. 5: psi(t/T)."""
    plt = _pyplot()
    s = np.linspace(0.0, 1.0, 201)
    fig, ax = plt.subplots(figsize=(5, 3.5), layout="constrained")
    ax.plot(s, psi(s), "k-")
    ax.set_xlabel("t / T")
    ax.set_ylabel(r"$\psi(t/T)$")
    ax.set_title(r"Fig. 5: COP progression $\psi(t/T)$ (eq. 16)")
    ax.grid(alpha=0.3)
    return _save(fig, path)


def fig_stick(model: ModelParams, res: GaitResult, path: Path, title: str, frames: int = 10,
              spread: float = 0.45) -> Path:
    """Stick figures of one step, ``frames`` instants side by side.

    Each frame is drawn where the walker is (the hip moves forward over the fixed stance foot),
    shifted by a further ``spread`` m per frame so the frames do not overlap (0: true positions).
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(14, 4.2), layout="constrained")
    ax.set_title(title)
    ax.set_aspect("equal")
    ax.set_ylabel("y (m)")
    traj = res.trajectory
    if traj is None or not res.bvp.success:
        ax.text(0.5, 0.5, f"no solution: {res.message}", transform=ax.transAxes, ha="center", wrap=True)
        return _save(fig, path)
    biped = Biped(model, res.case)
    foot = model.foot
    K = len(traj.t)
    idx = np.unique(np.linspace(0, K - 1, frames).round().astype(int))
    cmap = plt.get_cmap("viridis")
    xs: list[float] = []
    for j, k in enumerate(idx):
        x, _ = biped.full_state(traj.q[k], traj.qdot[k])
        dx = np.array([j * spread, 0.0])
        hip = x[5:7] + dx
        a1, n1 = biped.ankle(x, 1) + dx, biped.knee(x, 1) + dx
        a2, n2 = biped.ankle(x, 2) + dx, biped.knee(x, 2) + dx
        top = hip + biped.l_trunk * np.array([-math.sin(x[4]), math.cos(x[4])])
        c = cmap(j / max(1, len(idx) - 1) * 0.85)
        ax.plot([a1[0], n1[0], hip[0]], [a1[1], n1[1], hip[1]], "-", color=c, lw=1.8)
        ax.plot([hip[0], n2[0], a2[0]], [hip[1], n2[1], a2[1]], "--", color=c, lw=1.4)
        ax.plot([hip[0], top[0]], [hip[1], top[1]], "-", color=c, lw=2.4)
        for a, ls in ((a1, "-"), (a2, "--")):
            sole = a[1] - foot.ankle_height
            ax.plot([a[0], a[0]], [a[1], sole], ls, color=c, lw=1.0)
            ax.plot([a[0] - foot.heel, a[0] + foot.cop_end], [sole, sole], ls, color=c, lw=1.6)
        ax.plot(*hip, "o", color=c, ms=3)
        ax.annotate(f"t={traj.t[k]:.2f}", top + np.array([0.0, 0.04]), ha="center", fontsize=8, color=c)
        xs += [a1[0], a2[0], top[0], hip[0]]
    ax.axhline(0.0, color="0.4", lw=1.0)
    ax.set_xlim(min(xs) - 0.15, max(xs) + 0.15)
    ax.set_ylim(-0.05, biped.leg_length + biped.l_trunk + foot.ankle_height + 0.15)
    note = "stance leg solid, swing leg dashed, t in s"
    if spread:
        note += f"; frame j drawn {spread:g}*j m further forward than its position"
    ax.set_xlabel(f"x (m)   [{note}]")
    return _save(fig, path)


def fig_ground_reaction(headline: Comparison, path: Path) -> Path:
    """Fig. 9: horizontal and vertical ground reaction over the step."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
    for res in (headline.alone, headline.exo):
        st = STYLE[res.case.value]
        if res.trajectory is None:
            for ax in axes:
                ax.text(0.5, 0.5 if res.case.value == "exo" else 0.4, f"{st['label']}: no solution",
                        transform=ax.transAxes, ha="center")
            continue
        tr = res.trajectory
        axes[0].plot(tr.t, tr.r[:, 0], **st)
        axes[1].plot(tr.t, tr.r[:, 1], **st)
    spec = headline.exo.spec
    labels = ((axes[0], r"$r_{1x}$ (N)", "a) horizontal"), (axes[1], r"$r_{1y}$ (N)", "b) vertical"))
    for ax, lab, name in labels:
        ax.set_xlabel("t (s)")
        ax.set_ylabel(lab)
        ax.set_title(f"{name} (L = {spec.step_length:g} m, T = {spec.step_duration:g} s)")
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Fig. 9: ground reaction in single support")
    return _save(fig, path)


def fig_energy(points: Sequence[SweepPoint], attr: str, path: Path, title: str, ylabel: str) -> Path:
    """Figs. 10-12: one energy along both sweeps; failed points as 'x' on the horizontal axis."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
    panels = (("T", "step_duration", "T (s)", "a) L = 0.5 m"), ("L", "step_length", "L (m)", "b) T = 0.45 s"))
    for ax, (sweep, xattr, xlabel, sub) in zip(axes, panels, strict=True):
        any_failed = False
        for case in ("alone", "exo"):
            rows = sorted((p for p in points if p.case == case and p.sweep == sweep),
                          key=lambda p: getattr(p, xattr))
            if not rows:
                continue
            x = np.array([getattr(p, xattr) for p in rows])
            y = np.array([float(getattr(p, attr)) for p in rows])  # NaN where not solved
            st = STYLE[case]
            ax.plot(x, y, marker=".", **st)
            bad = x[~np.isfinite(y)]
            if bad.size:
                any_failed = True
                ax.plot(bad, np.zeros_like(bad), "x", color=st["color"], ms=9, mew=2, clip_on=False,
                        transform=ax.get_xaxis_transform(),
                        label=f"{st['label']}: no solution ({bad.size})")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(sub)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, title="x on the axis: solver failed" if any_failed else None,
                  title_fontsize=7)
    fig.suptitle(title)
    return _save(fig, path)


def write_figures(model: ModelParams, out_dir: str | Path, points: Sequence[SweepPoint] | None = None,
                  options: SolverOptions | None = None, headline: Comparison | None = None
                  ) -> list[Path]:
    """Write the PNGs of Figs. 5, 7-12 into ``out_dir``; runs the sweep if ``points`` is None.

    ``headline`` (both walkers at L = 0.5 m, T = 0.45 s) is solved if not given.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if headline is None:
        headline = compare(model, GaitSpec(0.5, 0.45), options)
    if points is None:
        points = run_sweep(model, options)
    spec = headline.exo.spec
    where = f"L = {spec.step_length:g} m, T = {spec.step_duration:g} s"
    return [
        fig_psi(out / "fig5_psi.png"),
        fig_stick(model, headline.alone, out / "fig7_stick_alone.png", f"Fig. 7: biped alone, {where}"),
        fig_stick(model, headline.exo, out / "fig8_stick_exo.png",
                  f"Fig. 8: biped with exoskeleton, {where}"),
        fig_ground_reaction(headline, out / "fig9_ground_reaction.png"),
        fig_energy(points, "W_ss", out / "fig10_Wss.png", "Fig. 10: single-support energy",
                   r"$W_{ss}$ (J)"),
        fig_energy(points, "W_ds", out / "fig11_Wds.png", "Fig. 11: double-support energy",
                   r"$W_{ds}$ (J)"),
        fig_energy(points, "W", out / "fig12_W.png", "Fig. 12: energy per step",
                   r"$W = W_{ss} + W_{ds}$ (J)"),
    ]


def fig_campaign_grid(summary: Sequence[dict[str, Any]], delays: Sequence[float], rates: Sequence[float],
                      path: Path, policy: str) -> Path:
    """Heat maps of the walked economy, the fall rate and the steps walked over brake delay (s) x insole
    rate (Hz), from the rows of :func:`exo_core.studies.campaign.summarise` of one policy's grid."""
    plt = _pyplot()
    econ = np.full((len(rates), len(delays)), np.nan)
    falls = np.full((len(rates), len(delays)), np.nan)
    steps = np.full((len(rates), len(delays)), np.nan)
    for r in summary:
        i, j = list(rates).index(r["insole_rate"]), list(delays).index(r["profile_engage_delay"])
        econ[i, j] = 100.0 * r["economy"] if r["economy"] is not None else np.nan
        falls[i, j] = r["falls"] / r["walks"]
        steps[i, j] = r["steps"] / r["walks"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 3.8), layout="constrained")
    for ax, data, title, cmap, unit, lim in ((axes[0], econ, "walked economy", "viridis", "%", (0.0, 50.0)),
                                             (axes[1], falls, "fall rate", "magma_r", "", (0.0, 1.0)),
                                             (axes[2], steps, "steps walked per walk", "viridis", " ",
                                              (0.0, max(1.0, float(np.nanmax(steps)))))):
        im = ax.imshow(data, origin="lower", aspect="auto", cmap=cmap, vmin=lim[0], vmax=lim[1])
        ax.set_xticks(range(len(delays)), [f"{1e3 * d:g}" for d in delays])
        ax.set_yticks(range(len(rates)), [f"{r:g}" for r in rates])
        ax.set_xlabel("brake engage = release delay [ms]")
        ax.set_ylabel("insole rate [Hz]")
        ax.set_title(f"{policy}: {title}")
        for (i, j), v in np.ndenumerate(data):
            ax.text(j, i, "none" if np.isnan(v) else f"{v:.0f}{unit}" if unit else f"{v:.1f}",
                    ha="center", va="center", color="k" if np.isnan(v) else "w", fontsize=8)
        fig.colorbar(im, ax=ax)
    return _save(fig, path)


def fig_readings_tornado(effects: Sequence[dict[str, Any]], ours: Mapping[str, Any], path: Path, title: str,
                         target: float | None = None) -> Path:
    """Tornado charts, one panel per quantity: the economy and each walker's W_ss and W_ds under each
    choice's other readings alone (``effects`` of :func:`exo_core.studies.readings.effects`) as bars from
    ours (``ours``: our reading's row), in one order for all panels (largest economy change first);
    ``target``: the paper's economy, a reference line. Readings without a gait are marked."""
    plt = _pyplot()
    rows = sorted(effects, key=lambda e: -abs(e["d_economy"]) if math.isfinite(e["d_economy"]) else 1.0)
    panels = (("economy", "economy (%)", 100.0), ("alone_W_ss", "W_ss alone (J)", 1.0),
              ("exo_W_ss", "W_ss exo (J)", 1.0), ("alone_W_ds", "W_ds alone (J)", 1.0),
              ("exo_W_ds", "W_ds exo (J)", 1.0))
    fig, axes = plt.subplots(1, len(panels), figsize=(15.0, 0.45 * len(rows) + 1.5), sharey=True)
    for ax, (key, label, scale) in zip(axes, panels, strict=True):
        base = scale * float(ours[key])
        for i, e in enumerate(reversed(rows)):
            d = e[f"d_{key}"]
            if math.isfinite(d):
                ax.barh(i, scale * d, left=base, color="tab:red" if d < 0 else "tab:blue")
            else:
                ax.text(base, i, "  no gait", va="center", fontsize=7)
        ax.axvline(base, color="k", lw=1, label=f"ours {base:.1f}")
        if key == "economy" and target is not None:
            ax.axvline(100 * target, color="tab:green", ls="--", lw=1, label=f"paper {100 * target:.0f} %")
        ax.set_xlabel(label, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7, loc="best")
    names = [f"{e['choice']} = {e['level']}" for e in reversed(rows)]
    axes[0].set_yticks(range(len(rows)), names, fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()  # the choices' labels inside the figure
    return _save(fig, path)
