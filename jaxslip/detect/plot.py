"""Detection figure like the thesis's Fig. 5.2/5.3: ΔV̄, ΔP, thresholds, contact, flags."""

import numpy as np

LEGS = ("LF", "RF", "LH", "RH")


def _stripes(ax, t, mask, color, alpha, label=None):
    """Shades the time spans where mask is true."""
    mask = np.asarray(mask, bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    for k, (a, b) in enumerate(zip(edges[::2], edges[1::2], strict=True)):
        ax.axvspan(t[a], t[b - 1], color=color, alpha=alpha, lw=0, label=label if k == 0 else None)


def detection_figure(t, result, eps_p: float):
    """Builds the figure (4 legs x [ΔV̄, ΔP, flag]); the caller saves it.

    Args:
      t: (T,) time [s].
      result: dict with ``dv_bar``, ``dp``, ``slip``, ``contact`` (T, 4), ``eps_v`` (4,).
      eps_p: the ΔP threshold [m].

    Returns:
      A ``matplotlib.figure.Figure`` (not attached to pyplot).
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 9), layout="constrained")
    axes = fig.subplots(4, 3, sharex=True)
    t = np.asarray(t) - float(t[0])
    for i, leg in enumerate(LEGS):
        contact, slip = result["contact"][:, i], result["slip"][:, i]
        ax_v, ax_p, ax_f = axes[i]
        for ax in axes[i]:
            _stripes(ax, t, contact, "tab:blue", 0.12, "contact")
            _stripes(ax, t, slip, "tab:red", 0.25, "slip flag")
        ax_v.plot(t, result["dv_bar"][:, i], lw=0.8, color="k")
        if np.isfinite(result["eps_v"][i]):
            ax_v.axhline(result["eps_v"][i], color="tab:red", ls="--", lw=0.8, label="ε_v")
        ax_p.plot(t, result["dp"][:, i], lw=0.8, color="k")
        ax_p.axhline(eps_p, color="tab:red", ls="--", lw=0.8, label="ε_p")
        ax_f.step(t, slip.astype(float), where="post", color="tab:red", lw=0.9)
        ax_f.set_ylim(-0.1, 1.1)
        ax_v.set_ylabel(f"{leg}\nΔV̄ (filtered)")
        ax_p.set_ylabel("ΔP [m]")
        ax_f.set_ylabel("flag β")
    axes[0, 0].set_title("scaled velocity deviation (eq. 4.2.3)")
    axes[0, 1].set_title("position deviation (eq. 4.2.6)")
    axes[0, 2].set_title("slip flags (eq. 4.2.4 ∧ 4.2.9)")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(loc="upper right", fontsize=7)
    axes[0, 1].legend(loc="upper right", fontsize=7)
    return fig
