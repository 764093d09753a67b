"""Draw the experiment arenas (PNG + TOML sidecar) into arenas/.  Deterministic; rerun to regenerate.

Shapes are drawn to resemble the paper's figures: an irregular polygonal room with wall
protrusions (Figs. 1-5), and obstacle fields (Figs. 6-8).  Sizes 150-416 px.
"""
from pathlib import Path

from PIL import Image, ImageDraw
import numpy as np

OUT = Path(__file__).resolve().parent.parent / "arenas"
WALL, HAB, OBST, SRC = 100, 0, 190, 255


def room(w=260, h=200):
    """An irregular polygon with two protrusions from the walls (the paper's Fig. 1 room)."""
    im = Image.new("L", (w, h), WALL)
    d = ImageDraw.Draw(im)
    poly = [(12, 40), (60, 14), (120, 30), (170, 10), (246, 34), (250, 110), (232, 186),
            (150, 176), (96, 190), (20, 168), (8, 100)]
    d.polygon(poly, fill=HAB)
    # Wall protrusions into the room: the shortest path must bend around them.
    d.polygon([(120, 30), (140, 28), (132, 112), (124, 112)], fill=WALL)
    d.polygon([(150, 176), (175, 180), (182, 96), (170, 94)], fill=WALL)
    return im


def dot(d, x, y, r=2, v=SRC):
    d.ellipse([x - r, y - r, x + r, y + r], fill=v)


def write(name, im, toml):
    im.save(OUT / f"{name}.png")
    (OUT / f"{name}.toml").write_text(toml.strip() + "\n")


def main():
    OUT.mkdir(exist_ok=True)
    # Fig. 1: two sources at the far ends of the room.
    im = room()
    d = ImageDraw.Draw(im)
    dot(d, 30, 100)
    dot(d, 228, 120)
    write("fig1", im, """
# Fig. 1: two sources; the shrinking blob forms the shortest path between them.
[arena]
obstacle_mode = "solid"
coverage = "habitable"
population = 24000
sources = [[30, 100], [228, 120]]
""")
    # Fig. 2-4: four numbered sources (1 and 4 outermost, 2 and 3 inner).
    pts = [(30, 100), (105, 150), (155, 60), (228, 120)]
    im = room()
    d = ImageDraw.Draw(im)
    for x, y in pts:
        dot(d, x, y)
    src = ", ".join(f"[{x}, {y}]" for x, y in pts)
    base = f"""
[arena]
obstacle_mode = "solid"
coverage = "habitable"
population = 24000
sources = [{src}]
"""
    write("fig2", im, "# Fig. 2: four numbered sources give a network.\n" + base)
    write("fig3", im, "# Fig. 3: sources 2 and 3 removed at step 4000.\n" + base + """
[[events]]
step = 4000
remove_sources = [2, 3]
""")
    write("fig4", im, "# Fig. 4: sources 2 and 4 removed at step 4000.\n" + base + """
[[events]]
step = 4000
remove_sources = [2, 4]
""")
    # Fig. 5: other source points; wall repellent switched on, then made stronger.
    im = room()
    d = ImageDraw.Draw(im)
    dot(d, 40, 60)
    dot(d, 220, 160)
    write("fig5", im, """
# Fig. 5: collision-free paths.  Repellent off until step 5000, on (x1) until 7500, then x2.
[arena]
obstacle_mode = "solid"
coverage = "habitable"
population = 24000
sources = [[40, 60], [220, 160]]

[[events]]
step = 5000
wall_repellent = 1.0

[[events]]
step = 7500
wall_repellent = 2.0
""")
    # Figs. 6/7: a rectangular room with a few obstacles between the sources.
    def obstacle_room():
        im = Image.new("L", (240, 180), WALL)
        d = ImageDraw.Draw(im)
        d.polygon([(10, 20), (120, 8), (230, 22), (232, 160), (120, 172), (8, 158)], fill=HAB)
        for box in ([70, 40, 100, 80], [70, 100, 100, 140], [140, 25, 165, 70], [140, 85, 170, 150]):
            d.rectangle(box, fill=OBST)
        dot(d, 25, 90)
        dot(d, 215, 90)
        return im
    write("fig6", obstacle_room(), """
# Fig. 6: solid obstacles; the blob initialised around them keeps multiple paths.
[arena]
obstacle_mode = "solid"
coverage = "habitable"
population = 24000
sources = [[25, 90], [215, 90]]
""")
    write("fig7", obstacle_room(), """
# Fig. 7: the same arena, obstacles in exposure mode: whole-arena coverage and slower shrinkage.
[arena]
obstacle_mode = "exposure"
coverage = "all"
population = 24000
sources = [[25, 90], [215, 90]]

[params]
removal_interval = 4
""")
    # Fig. 8: a complex field of round obstacles.
    rng = np.random.default_rng(8)
    im = Image.new("L", (300, 220), WALL)
    d = ImageDraw.Draw(im)
    d.rectangle([6, 6, 293, 213], fill=HAB)
    placed = []
    while len(placed) < 16:
        x, y, r = rng.uniform(55, 245), rng.uniform(25, 195), rng.uniform(8, 16)
        if all(np.hypot(x - a, y - b) > r + c + 12 for a, b, c in placed):
            placed.append((x, y, r))
            d.ellipse([x - r, y - r, x + r, y + r], fill=OBST)
    dot(d, 22, 110)
    dot(d, 278, 110)
    write("fig8", im, """
# Fig. 8: complex obstacle field in exposure mode.
[arena]
obstacle_mode = "exposure"
coverage = "all"
population = 45000
sources = [[22, 110], [278, 110]]

[params]
removal_interval = 4
""")


if __name__ == "__main__":
    main()
