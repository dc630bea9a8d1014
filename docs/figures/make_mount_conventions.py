"""Write docs/figures/mount-conventions.svg (the mount-frame and torque-rod conventions of
docs/shaking.md). Plain Python, no plotting library: ``python docs/figures/make_mount_conventions.py``."""

import math
from pathlib import Path

W, H = 1060, 450
out = []


def line(x1, y1, x2, y2, color="#333", width=2, arrow=False, dash=None):
    a = ' marker-end="url(#arrow-%s)"' % color.strip("#") if arrow else ""
    d = f' stroke-dasharray="{dash}"' if dash else ""
    out.append(f'<line x1="{x1:.1f}" y1="{y1:.1f}" x2="{x2:.1f}" y2="{y2:.1f}" stroke="{color}" '
               f'stroke-width="{width}"{a}{d}/>')


def text(x, y, s, size=14, color="#222", anchor="start", italic=False, weight="normal"):
    st = ' font-style="italic"' if italic else ""
    out.append(f'<text x="{x:.1f}" y="{y:.1f}" font-size="{size}" fill="{color}" '
               f'text-anchor="{anchor}" font-weight="{weight}"{st}>{s}</text>')


COLORS = {"#c0392b", "#1f5fa8", "#7b4fa8", "#333", "#999", "#2a9d5c"}
defs = "".join(
    f'<marker id="arrow-{c.strip("#")}" viewBox="0 0 10 10" refX="9" refY="5" markerWidth="7" '
    f'markerHeight="7" orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" fill="{c}"/></marker>'
    for c in COLORS)

# ------------------------------------------------------------------ left: the mount frame
text(20, 30, "Mount frame M (side view: x rearward →, z up)", 16, weight="bold")
ox, oy, L = 230, 215, 125
line(ox, oy, ox + L, oy, "#999", 2, True)
text(ox + L + 6, oy + 5, "x_P", 14, "#777", italic=True)
line(ox, oy, ox, oy - L, "#999", 2, True)
text(ox - 8, oy - L - 8, "z_P", 14, "#777", italic=True)
pitch = math.radians(30.0)
# rotation about y by +30°: x_M = (cos, 0, -sin), z_M = (sin, 0, cos); on screen z is up (−y)
xm = (math.cos(pitch), -math.sin(pitch))
zm = (math.sin(pitch), math.cos(pitch))
line(ox, oy, ox + L * xm[0], oy - L * xm[1], "#c0392b", 3, True)
text(ox + L * xm[0] + 6, oy - L * xm[1] + 16, "x_M", 15, "#c0392b", italic=True)
line(ox, oy, ox + L * zm[0], oy - L * zm[1], "#1f5fa8", 3, True)
text(ox + L * zm[0] + 6, oy - L * zm[1] - 4, "z_M", 15, "#1f5fa8", italic=True)
r = 60
out.append(f'<path d="M {ox:.1f} {oy - r:.1f} A {r} {r} 0 0 1 {ox + r * math.sin(pitch):.1f} '
           f'{oy - r * math.cos(pitch):.1f}" fill="none" stroke="#2a9d5c" stroke-width="2"/>')
text(ox + 14, oy - r - 8, "pitch 30°", 13, "#2a9d5c")
out.append(f'<circle cx="{ox}" cy="{oy}" r="6" fill="#333"/>')
text(ox - 12, oy + 22, "mount A", 13, anchor="end")
for k, s in enumerate([
        "axes_deg = [yaw, pitch, roll] (ZYX, degrees)",
        "R_PM = Rz(yaw)·Ry(pitch)·Rx(roll): columns x_M, y_M, z_M in P",
        "δ_M = R_PMᵀ δ_P,   u_M = R_PMᵀ u_P",
        "F_M = K_M δ_M + C_M u_M  (3×3 symmetric, or per axis)",
        "F_P = R_PM F_M",
        "outputs F_A_x…, defl_A_x… along x_M, y_M, z_M; Fg_A_x… in P"]):
    text(20, 322 + 19 * k, s, 13)

# ------------------------------------------------------------------ right: the torque rod
X0 = 560
text(X0, 30, "Torque rod (link R)", 16, weight="bold")
out.append(f'<rect x="{X0 + 10}" y="90" width="190" height="150" rx="26" fill="#f3f5f8" '
           'stroke="#5a6b7b" stroke-width="2"/>')
text(X0 + 105, 170, "powertrain P", 14, "#5a6b7b", anchor="middle")
pe = (X0 + 200, 140)
ce = (X0 + 420, 105)
line(pe[0], pe[1], ce[0], ce[1], "#7b4fa8", 7)
out.append(f'<circle cx="{pe[0]}" cy="{pe[1]}" r="7" fill="#7b4fa8"/>')
out.append(f'<rect x="{ce[0] - 8}" y="{ce[1] - 8}" width="16" height="16" fill="#333"/>')
for k in range(5):
    line(ce[0] - 20 + 10 * k, ce[1] + 14, ce[0] - 28 + 10 * k, ce[1] + 24, "#333", 1.5)
line(ce[0] - 24, ce[1] + 14, ce[0] + 24, ce[1] + 14, "#333", 2)
text(pe[0] + 12, pe[1] + 28, "powertrain end ρ", 12.5)
text(pe[0] + 12, pe[1] + 44, "(powertrain_mm, fixed in P)", 12.5)
text(ce[0], ce[1] - 18, "chassis end x_c", 12.5, anchor="middle")
text(ce[0] - 70, ce[1] + 44, "(chassis_mm + drive R_x, R_y, R_z)", 12.5, anchor="middle")
dx, dy = ce[0] - pe[0], ce[1] - pe[1]
n = math.hypot(dx, dy)
ux, uy = dx / n, dy / n
line(pe[0] + 30 * ux, pe[1] + 30 * uy - 45, pe[0] + 110 * ux, pe[1] + 110 * uy - 45,
     "#c0392b", 2.5, True)
text(pe[0] + 10, pe[1] - 70, "n = (x_c − x − Rρ) / L", 13, "#c0392b")
for k, s in enumerate([
        "L = |x_c − x − Rρ|  (geometrically exact)",
        "F = k (L − L0) + c L̇,  tension positive",
        "force on the powertrain: F n (pulls it towards x_c)",
        "L0 = free_length_mm, or the length at t = 0",
        "outputs F_R [N], L_R = L − L0 [mm]",
        "modes: axial k n nᵀ + geometric (F/L)(I − n nᵀ)"]):
    text(X0, 322 + 19 * k, s, 13)

svg = (f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" '
       'font-family="DejaVu Sans, Arial, sans-serif">'
       f'<defs>{defs}</defs><rect width="{W}" height="{H}" fill="#fff"/>' + "".join(out) + "</svg>\n")
Path(__file__).with_name("mount-conventions.svg").write_text(svg, encoding="utf-8")
print("wrote", Path(__file__).with_name("mount-conventions.svg"))
