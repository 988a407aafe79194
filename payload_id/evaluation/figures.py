"""PNG figures analogous to the paper's Figures 3-11 (matplotlib, the package's ``[plot]`` extra).

Every function takes plain arrays / dicts and an output path, writes one small PNG (Agg backend,
~90 dpi) with labelled axes, units and a legend, and returns the path. The data come from
:mod:`payload_id.evaluation.reproduce`.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from payload_id.extras import install_hint

DPI = 90
COLORS = {"paper": "tab:gray", "modal": "tab:orange", "ml": "tab:red", "rls": "tab:blue",
          "apsa": "tab:green", "batch_ls": "tab:purple", "frequency": "tab:cyan"}
MARKERS = {"paper": "x", "modal": "s", "ml": "o", "rls": "^", "apsa": "v", "batch_ls": "D",
           "frequency": "P"}


def _plt():
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(f"the figures need matplotlib: {install_hint('plot')} "
                          "(or pip install matplotlib)") from exc
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 8, "axes.titlesize": 9, "legend.fontsize": 7,
                         "axes.grid": True, "grid.alpha": 0.3, "lines.linewidth": 1.0})
    return plt


def _save(fig, path) -> Path:
    path = Path(path)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI, bbox_inches="tight", pil_kwargs={"optimize": True})
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def input_torque(t: np.ndarray, tau: np.ndarray, path) -> Path:
    """Figure 3: the designed input torque."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 2.6))
    ax.plot(t, tau, color="k", label=r"$\tau = 50\,\sin(3.5\,t)$, $0 \leq t \leq 1.8$ s")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(r"joint torque $\tau$ [N m]")
    ax.set_title("Fig. 3 analogue: input torque (ZOH samples, dt = 1 ms)")
    ax.legend(loc="upper right")
    return _save(fig, path)


def responses(t: np.ndarray, clean: np.ndarray, noisy: np.ndarray, labels: Sequence[str],
              units: Sequence[str], title: str, path, noise: float = 0.05,
              zoom: tuple[float, float] = (0.90, 0.95)) -> Path:
    """Figures 4 / 5: outputs, noise-free and one noisy run; one row per channel, the whole
    record on the left and a ``zoom`` [s] on the right (at full scale the 990 rad/s mode's
    ripple in the velocities is a dense band that hides the noise)."""
    plt = _plt()
    n = len(labels)
    fig, axes = plt.subplots(n, 2, figsize=(7.5, 1.65 * n + 0.5), squeeze=False,
                             gridspec_kw={"width_ratios": (2.2, 1)})
    sel = (t >= zoom[0]) & (t <= zoom[1])
    for k in range(n):
        for j, ax in enumerate(axes[k]):
            m = slice(None) if j == 0 else sel
            ax.plot(t[m], noisy[k][m], color="tab:blue", alpha=0.5 if j == 0 else 0.8,
                    lw=0.6 if j == 0 else 0.9, label=f"measured ({100 * noise:g} % noise)")
            ax.plot(t[m], clean[k][m], color="k", lw=0.5 if j == 0 else 1.1, label="noise-free")
            ax.set_ylabel(f"{labels[k]} [{units[k]}]")
            ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
            if k == n - 1:
                ax.set_xlabel("time t [s]")
        if k == 0:
            axes[k][0].set_title("whole record")
            axes[k][1].set_title(f"zoom {zoom[0]:g}-{zoom[1]:g} s")
            axes[k][0].legend(loc="best")
        axes[k][0].axvspan(zoom[0], zoom[1], color="tab:orange", alpha=0.25, lw=0)
    fig.suptitle(title, fontsize=9)
    return _save(fig, path)


def okid_prediction_error(t: np.ndarray, errors: np.ndarray, labels: Sequence[str],
                          scale: np.ndarray, path, noise: float = 0.05) -> Path:
    """Figure 6: (a) one-step prediction error of the OKID observer model for the first
    outputs, divided by each output's RMS, (b) its running variance (same units)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(7.5, 2.9))
    styles = ["-", "--", ":"]
    for k in range(errors.shape[0]):
        e = errors[k] / scale[k]
        axes[0].plot(t, e, ls="-", lw=0.4, alpha=0.7, label=labels[k])
        run_var = np.cumsum(e**2) / np.arange(1, e.size + 1)
        axes[1].semilogy(t, run_var, ls=styles[k % 3], label=labels[k])
    axes[1].axhline(noise**2, color="k", lw=0.7, ls="-.", label=f"noise variance ({100 * noise:g} %)^2")
    axes[0].set_xlabel("time t [s]")
    axes[0].set_ylabel("prediction error / output RMS [-]")
    axes[0].set_title(f"(a) OKID one-step prediction error, {100 * noise:g} % noise")
    emax = max(float(np.max(np.abs(errors[k] / scale[k]))) for k in range(errors.shape[0]))
    axes[0].set_ylim(-1.1 * emax, 1.45 * emax)       # room for the legend above the data
    axes[0].legend(loc="upper right", ncol=3, framealpha=0.9)
    axes[1].set_xlabel("time t [s]")
    axes[1].set_ylabel("running variance [-]")
    axes[1].set_title("(b) running variance of the error")
    axes[1].legend(loc="lower right")
    fig.suptitle("Fig. 6 analogue", fontsize=9)
    return _save(fig, path)


def singular_values(curves: Mapping[str, np.ndarray], order: int, path) -> Path:
    """Figure 7: Hankel singular values (normalised to the largest) of the OKID Markov
    parameters for each data set in ``curves``."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3))
    for i, ((label, s), m) in enumerate(zip(curves.items(), ("o", "s", "^", "v"))):
        s = np.asarray(s, float)
        k = min(len(s), 20)
        ax.semilogy(np.arange(1, k + 1), s[:k] / s[0], marker=m, ms=7 - 2 * i,
                    mfc="none" if i == 0 else None, lw=1.6 if i == 0 else 1.0, label=label)
    ax.axvline(order + 0.5, color="k", ls="--", lw=0.8, label=f"model order 2N = {order}")
    ax.set_xlabel("singular value index")
    ax.set_ylabel("singular value / largest [-]")
    ax.set_title("Fig. 7 analogue: Hankel singular values (OKID/ERA)")
    ax.set_xticks(range(1, 21, 2))
    ax.legend(loc="lower left")
    return _save(fig, path)


def validation(t: np.ndarray, truth: np.ndarray, models: Mapping[str, np.ndarray],
               labels: Sequence[str], units: Sequence[str], path) -> Path:
    """Figure 8: responses of the original and the identified models to the test input from
    rest. ``models`` maps a label to the (channels, K) response; responses that leave 3x the true
    range are clipped and marked as diverging in the legend."""
    plt = _plt()
    n = len(labels)
    fig, axes = plt.subplots(2, int(math.ceil(n / 2)), figsize=(7.5, 4.8), squeeze=False)
    styles = ["--", ":", "-."]
    for k in range(n):
        ax = axes[k % 2][k // 2]
        ax.plot(t, truth[k], color="k", lw=1.4, label="original model")
        span = max(float(np.ptp(truth[k])), 1e-300)
        lo, hi = float(truth[k].min()) - span, float(truth[k].max()) + span
        for (label, y), ls in zip(models.items(), styles):
            yk = np.asarray(y[k], float)
            bad = (not np.all(np.isfinite(yk))) or yk.max() > hi + 2 * span or yk.min() < lo - 2 * span
            ax.plot(t, np.clip(np.nan_to_num(yk, nan=hi), lo, hi), ls=ls,
                    label=label + (" (diverges, clipped)" if bad else ""))
        ax.set_ylim(lo, hi)
        ax.set_xlabel("time t [s]")
        ax.set_ylabel(f"{labels[k]} [{units[k]}]")
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    handles, names = axes[0][0].get_legend_handles_labels()
    fig.suptitle("Fig. 8 analogue: test responses of the original and identified models "
                 "(zero initial state)", fontsize=9)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    fig.legend(handles, names, loc="lower center", ncol=2, fontsize=7)
    path = Path(path)
    fig.savefig(path, dpi=DPI, bbox_inches="tight", pil_kwargs={"optimize": True})
    plt.close(fig)
    return path


def ae_scatter(errors: Mapping[str, np.ndarray], labels: Mapping[str, str], path,
               zoom: Sequence[str] = ("modal", "ml")) -> Path:
    """Figure 9: absolute errors (AE_m, AE_J) of every run per method, with a circle of the
    largest |AE| of each method (normalised by the truth, in %, so both axes compare).
    (b) zooms on the methods in ``zoom``."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(7.5, 4.4))
    for ax, keys, title in ((axes[0], list(errors), "(a) all methods"),
                            (axes[1], [k for k in errors if k in zoom], "(b) zoom: " + ", ".join(
                                labels.get(k, k) for k in zoom))):
        rmax_all = 0.0
        for m in keys:
            e = np.asarray(errors[m], float)
            e = e[np.all(np.isfinite(e), axis=1)]
            if e.size == 0:
                ax.scatter([], [], s=12, marker=MARKERS.get(m, "o"), color=COLORS.get(m),
                           label=f"{labels.get(m, m)}: no estimate")
                continue
            ax.scatter(e[:, 0], e[:, 1], s=12, marker=MARKERS.get(m, "o"), color=COLORS.get(m),
                       label=f"{labels.get(m, m)} (n = {len(e)})")
            r = float(np.max(np.hypot(e[:, 0], e[:, 1])))
            rmax_all = max(rmax_all, r)
            ax.add_patch(plt.Circle((0, 0), r, fill=False, color=COLORS.get(m), lw=0.7, ls="--"))
        lim = 1.1 * rmax_all if rmax_all > 0 else 1.0
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.axhline(0, color="k", lw=0.5)
        ax.axvline(0, color="k", lw=0.5)
        ax.set_xlabel(r"AE of $m_e$ / 100 kg [%]")
        ax.set_ylabel(r"AE of $J_e$ / 200 kg m$^2$ [%]")
        ax.set_title(title)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.17), ncol=2, fontsize=6.5,
                  frameon=False)
    fig.suptitle("Fig. 9 analogue: absolute errors per run (circles: largest error of each "
                 "method)", fontsize=9)
    return _save(fig, path)


def _bars(ax, values: Mapping[str, Sequence[float]], labels: Mapping[str, str], ylabel: str,
          title: str, log: bool) -> None:
    from matplotlib.patches import Patch
    from matplotlib.transforms import blended_transform_factory

    methods = list(values)
    x = np.arange(len(methods))
    wdt = 0.38
    missing = []
    for j, hatch in enumerate(("", "//")):
        v = np.array([values[m][j] for m in methods], float)
        ok = np.isfinite(v) & ((v > 0) if log else True)
        ax.bar(x[ok] + (j - 0.5) * wdt, v[ok], wdt, hatch=hatch,
               color=[COLORS.get(m, "k") for m, o in zip(methods, ok) if o], edgecolor="k", lw=0.5)
        missing += [int(xi) for xi in x[~ok]]
    if log:
        from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

        ax.set_yscale("log")
        ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlim(-0.6, len(methods) - 0.4)
    tr = blended_transform_factory(ax.transData, ax.transAxes)
    for xm in sorted(set(missing)):
        ax.text(xm, 0.04, "no estimate", rotation=90, ha="center", va="bottom", fontsize=7,
                transform=tr)
    ax.set_xticks(x)
    ax.set_xticklabels([labels.get(m, m) for m in methods], rotation=20, ha="right")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(handles=[Patch(facecolor="white", edgecolor="k", label=r"$m_e$ [kg]"),
                       Patch(facecolor="white", edgecolor="k", hatch="//",
                             label=r"$J_e$ [kg m$^2$]")], loc="upper left", fontsize=6)


def mad_sd_bars(mad: Mapping[str, Sequence[float]], sd: Mapping[str, Sequence[float]],
                labels: Mapping[str, str], path, runs: int) -> Path:
    """Figure 10: (a) MAD and (b) SD of (m_e, J_e) per method (log scale; n/a = no estimate)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(7.5, 3.2))
    _bars(axes[0], mad, labels, r"MAD [kg] or [kg m$^2$]",
          f"(a) mean absolute deviation, N = {runs}", True)
    _bars(axes[1], sd, labels, r"SD [kg] or [kg m$^2$]",
          f"(b) standard deviation (1/N), N = {runs}", True)
    fig.suptitle(r"Fig. 10 analogue: plain bars $m_e$, hatched bars $J_e$ (log scale)", fontsize=9)
    return _save(fig, path)


def rsd_bars(rsd: Mapping[str, Sequence[float]], labels: Mapping[str, str], path, runs: int) -> Path:
    """Figure 11: RSD = SD / AMV of (m_e, J_e) per method, % (log scale), with the paper's 5 %
    claim as a line."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3.2))
    _bars(ax, rsd, labels, "RSD [%]", f"Fig. 11 analogue: relative standard deviation, N = {runs}",
          True)
    ax.axhline(5.0, color="k", ls="--", lw=0.8)
    ax.text(len(rsd) - 0.5, 5.0, "paper's claim: RSD < 5 %", fontsize=6, ha="right", va="bottom")
    ax.set_ylim(top=max(ax.get_ylim()[1], 12.0))
    return _save(fig, path)
