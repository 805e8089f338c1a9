"""Detection figure like the thesis's Fig. 5.2/5.3, for any detector: signals, thresholds, flags."""

import numpy as np

from jaxslip.schema import LEGS


def _stripes(ax, t, mask, color, alpha, label=None):
    """Shades the time spans where mask is true."""
    mask = np.asarray(mask, bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    for k, (a, b) in enumerate(zip(edges[::2], edges[1::2], strict=True)):
        ax.axvspan(t[a], t[b - 1], color=color, alpha=alpha, lw=0, label=label if k == 0 else None)


def detection_figure(t, result: dict, panels):
    """Builds the figure (4 legs x [each signal, flag]); the caller saves it.

    Args:
      t: (T,) time [s].
      result: dict with ``slip``, ``contact`` (T, 4) and the signals named in ``panels``.
      panels: (signal name, threshold) pairs, one column each; a threshold is
        a number, (4,) per-leg values, or None (no line). For the thesis
        detector: ``[("dv_bar", eps_v), ("dp", eps_p)]``.

    Returns:
      A ``matplotlib.figure.Figure`` (not attached to pyplot).
    """
    from matplotlib.figure import Figure

    panels = list(panels)
    fig = Figure(figsize=(4.3 * (len(panels) + 1), 9), layout="constrained")
    axes = fig.subplots(4, len(panels) + 1, sharex=True, squeeze=False)
    t = np.asarray(t) - float(t[0])
    for i, leg in enumerate(LEGS):
        contact, slip = result["contact"][:, i], result["slip"][:, i]
        for ax in axes[i]:
            _stripes(ax, t, contact, "tab:blue", 0.12, "contact")
            _stripes(ax, t, slip, "tab:red", 0.25, "slip flag")
        for ax, (name, threshold) in zip(axes[i], panels, strict=False):
            ax.plot(t, result[name][:, i], lw=0.8, color="k")
            if threshold is not None:
                value = np.broadcast_to(np.asarray(threshold, float), (4,))[i]
                if np.isfinite(value):
                    ax.axhline(value, color="tab:red", ls="--", lw=0.8, label="threshold")
            ax.set_ylabel(f"{leg}\n{name}" if ax is axes[i][0] else name)
        ax_f = axes[i][-1]
        ax_f.step(t, slip.astype(float), where="post", color="tab:red", lw=0.9, label="flag β")
        ax_f.set_ylim(-0.1, 1.1)
        ax_f.set_ylabel("flag β")
    for ax, (name, _) in zip(axes[0], panels, strict=False):
        ax.set_title(name)
        ax.legend(loc="upper right", fontsize=7)
    axes[0][-1].set_title("slip flags")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    return fig


def panels_of(det, params, result: dict) -> list:
    """The figure's panels for a detector: each of its ``thresholds`` (signal, field) pairs.

    Calibrated thresholds are taken from ``result`` (what ``detect_log`` used).
    """
    out = []
    for signal, field in det.thresholds:
        out.append((signal, result.get(field, getattr(params, field))))
    return out
