"""What the mouth-strip figures (real_dev_figure.py, chart_frames_figure.py) share: one colour
per Hanna-Barbera mouth, the phones above the strips, the axis, legend and file."""
import numpy as np

from visemenet_core import mouth_measures as mm


def colours(plt) -> dict:
    """{mouth letter: colour}."""
    return dict(zip(mm.MOUTHS, plt.cm.tab10(np.arange(9))))


def finish(fig, ax, plt, phones, t0_s: float, t1_s: float, top: float, title: str, out: str) -> None:
    """Phone labels at height `top` over [t0_s, t1_s) (seconds), the axis and legend, then save."""
    for p in phones:
        if t0_s <= p.start < t1_s and mm.phone_key(p.label):
            ax.text((p.start + p.end) / 2, top, p.label, ha="center", fontsize=7, rotation=90)
            ax.axvline(p.start, color="0.85", lw=0.5, zorder=0)
    ax.set_xlim(t0_s, t1_s)
    ax.set_ylim(-0.2, top + 0.45)
    ax.set_yticks([])
    ax.set_xlabel("seconds")
    c = colours(plt)
    ax.legend(handles=[plt.Rectangle((0, 0), 1, 1, color=c[m]) for m in mm.MOUTHS],
              labels=list(mm.MOUTHS), ncol=9, loc="upper right", bbox_to_anchor=(1, -0.25), fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(out)
