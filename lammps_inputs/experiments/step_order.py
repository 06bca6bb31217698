#!/usr/bin/env python3
"""Step-order experiments (issue 3): a few grains, a few steps, every number at %.17g.

For each scenario this script writes a small data file, runs the real deck
lammps_inputs/in.oscillatory_shear (with the every-step dump hook), and replays the same
steps with an independent pure-Python model of LAMMPS' step order (the spec in
docs/lammps_step_order.md). It prints, per scenario, the largest difference between LAMMPS
and the model, and the same for deliberately WRONG variants of the model (one assumption
changed each), so each claim of the spec is tested by a variant that it rules out.

Python floats are IEEE doubles and the model evaluates LAMMPS' expressions in LAMMPS' order,
so the faithful model agrees with LAMMPS to round-off (the remaining differences come from
the order in which LAMMPS sums pair forces and which of the two ghost images of a pair it
keeps).

usage: python3 lammps_inputs/experiments/step_order.py [--keep DIR]
"""
import argparse
import math
import os
import subprocess
import sys
import tempfile

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
MY_PI = 3.14159265358979323846
MY_2PI = 6.28318530717958647692
DIAM = {1: 0.7, 2: 0.8, 3: 0.9, 4: 1.0}


def g17(x):
    return "%.17g" % x


# ----------------------------------------------------------------------------- I/O
def write_data(path, L, xy, grains):
    with open(path, "w") as f:
        f.write("granshear step-order experiment (units: lj reduced, m = k = d0 = 1)\n\n")
        f.write(f"{len(grains)} atoms\n4 atom types\n\n")
        for a in "xyz":
            f.write(f"0 {g17(L)} {a}lo {a}hi\n")
        f.write(f"{g17(xy)} 0 0 xy xz yz\n\nAtoms # sphere\n\n")
        for k, (t, x, v) in enumerate(grains, 1):
            d = DIAM[t]
            f.write(f"{k} {t} {g17(d)} {g17(1.0 / (math.pi / 6.0 * d * d * d))} "
                    f"{g17(x[0])} {g17(x[1])} {g17(x[2])}\n")
        f.write("\nVelocities\n\n")
        for k, (t, x, v) in enumerate(grains, 1):
            f.write(f"{k} {g17(v[0])} {g17(v[1])} {g17(v[2])} 0 0 0\n")


def read_dump(path):
    """-> list over steps of (step, {id: dict(col -> float)})"""
    frames = []
    with open(path) as f:
        lines = f.read().split("\n")
    i = 0
    while i < len(lines):
        if lines[i].startswith("ITEM: TIMESTEP"):
            step = int(lines[i + 1])
            n = int(lines[i + 3])
            cols = lines[i + 8].split()[2:]
            atoms = {}
            for line in lines[i + 9:i + 9 + n]:
                v = [float(s) for s in line.split()]
                row = dict(zip(cols, v))
                atoms[int(row["id"])] = row
            frames.append((step, atoms))
            i += 9 + n
        else:
            i += 1
    return frames


def read_thermo(path):
    """thermo lines of the log -> {step: {col: value}}"""
    out = {}
    with open(path) as f:
        lines = f.readlines()
    hdr = None
    for line in lines:
        w = line.split()
        if w and w[0] == "Step":
            hdr = w
            continue
        if hdr and w and w[0].isdigit() and len(w) == len(hdr):
            out[int(w[0])] = dict(zip(hdr, (float(s) for s in w)))
        elif hdr and w and w[0] == "Loop":
            hdr = None
    return out


def read_coeffs(path):
    kn, eta = {}, {}
    for line in open(path):
        w = line.split()
        if w[:1] == ["pair_coeff"]:
            i, j = int(w[1]), int(w[2])
            kn[(i, j)] = kn[(j, i)] = float(w[4])
            eta[(i, j)] = eta[(j, i)] = float(w[5])
            law = w[3]
    return law, kn, eta


# ----------------------------------------------------------------------------- model
class Model:
    """LAMMPS' order of operations for fix nve + pair granular + fix deform xy remap v
    (+ fix addforce) on one MPI rank; the `wrong` set switches one assumption off."""

    def __init__(self, L, xy, grains, masses, law, kn, eta, p, wrong=()):
        self.L, self.xy = L, xy
        self.p = p
        self.wrong = set(wrong)
        self.n = len(grains)
        self.type = [t for t, _, _ in grains]
        self.rad = [0.5 * DIAM[t] for t in self.type]
        self.x = [list(x) for _, x, _ in grains]
        self.v = [list(v) for _, _, v in grains]
        self.m = masses
        self.law, self.kn, self.eta = law, kn, eta
        self.dt = p["dt"]
        self.skin = p["skin"]
        self.h_rate = 0.0          # fix deform init(): 0 for variable / wiggle styles
        self.tilt_start = xy       # init(): tilt at the start of this run
        self.step = 0
        self.flip_pending = None
        self.flip_y_wraps = 0
        self.set_box()
        # read_data: Domain::remap() of every atom (lamda round trip for a triclinic box)
        for i in range(self.n):
            lam = self.x2lamda(self.x[i])
            self.x[i] = self.lamda2x(lam)
        if p["protocol"] == "sine" and p["ramp"] == "yes":
            # velocity ramp vx 0 vhi y ylo yhi sum yes: vx += vlo + fraction (vhi - vlo)
            vhi = float(g17(p["gamma0"] * p["omega"] * L))
            for i in range(self.n):
                fr = (self.x[i][1] - 0.0) / (L - 0.0)
                fr = min(max(fr, 0.0), 1.0)
                self.v[i][0] += 0.0 + fr * (vhi - 0.0)
        self.maxrad = {t: max(r for tt, r in zip(self.type, self.rad) if tt == t) for t in set(self.type)}

    # --- domain
    def set_box(self):
        L = self.L
        self.h = [L, L, L, 0.0, 0.0, self.xy]
        self.h_inv = [1.0 / L, 1.0 / L, 1.0 / L, -0.0 / (L * L), (0.0 * self.xy - L * 0.0) / (L * L * L),
                      -self.xy / (L * L)]

    def x2lamda(self, x):
        d = [x[0] - 0.0, x[1] - 0.0, x[2] - 0.0]
        hi = self.h_inv
        return [hi[0] * d[0] + hi[5] * d[1] + hi[4] * d[2], hi[1] * d[1] + hi[3] * d[2], hi[2] * d[2]]

    def lamda2x(self, lam):
        h = self.h
        return [h[0] * lam[0] + h[5] * lam[1] + h[4] * lam[2] + 0.0, h[1] * lam[1] + h[3] * lam[2] + 0.0,
                h[2] * lam[2] + 0.0]

    def corners(self):
        return [self.lamda2x([i, j, k]) for i in (0.0, 1.0) for j in (0.0, 1.0) for k in (0.0, 1.0)]

    # --- protocol (the deck's formulas, in LAMMPS' evaluation order)
    def disp_rate(self, n):
        p = self.p
        g0, w = p["gamma0"], p["omega"]
        t = float(n) * self.dt
        if p["protocol"] == "cosine":
            return g0 * (1.0 - math.cos(w * t)) * self.L, g0 * w * math.sin(w * t) * self.L
        T = 2.0 * MY_PI / w
        A = g0 * self.L
        delt = float(n - 0) * self.dt
        return A * math.sin(MY_2PI * delt / T), MY_2PI / T * A * math.cos(MY_2PI * delt / T)

    def body_force(self, i, n):
        p = self.p
        if p["sllod_force"] != "yes":
            return 0.0
        g0, w = p["gamma0"], p["omega"]
        t = float(n) * self.dt
        if "body_force_prev_time" in self.wrong:
            t = float(n - 1) * self.dt
        if p["protocol"] == "cosine":
            return self.m[i] * g0 * w * w * math.cos(w * t) * (self.x[i][1] - 0.0)
        return -self.m[i] * g0 * w * w * math.sin(w * t) * (self.x[i][1] - 0.0)

    # --- comm
    def pbc(self, lam):
        """Domain::pbc() on lamda coords; remap v with the CURRENT h_rate"""
        hr = 0.0 if "remap_v_off" in self.wrong else self.h_rate
        if "remap_uses_new_rate" in self.wrong:
            hr = self.disp_rate(self.step)[1]
        for i in range(self.n):
            l = lam[i]
            for a in (0, 2):
                if l[a] < 0.0:
                    l[a] += 1.0
                if l[a] >= 1.0:
                    l[a] -= 1.0
                    l[a] = max(l[a], 0.0)
            if l[1] < 0.0:
                l[1] += 1.0
                self.v[i][0] += hr
            if l[1] >= 1.0:
                l[1] -= 1.0
                l[1] = max(l[1], 0.0)
                self.v[i][0] -= hr

    def borders(self, lam):
        """ghost images within reach, built in lamda space (Comm::borders + lamda2x)"""
        self.pairs = []
        cutmax = max(self.maxrad.values()) * 2 + self.skin
        for i in range(self.n):
            for j in range(self.n):
                for ky in (-1, 0, 1):
                    for kx in (-1, 0, 1):
                        for kz in (-1, 0, 1):
                            if i == j:
                                continue
                            if (kx, ky, kz) == (0, 0, 0) and j <= i:
                                continue
                            lj = [lam[j][0] + kx, lam[j][1] + ky, lam[j][2] + kz]
                            xg = self.lamda2x(lj)
                            xi = self.x[i]
                            d = [xi[a] - xg[a] for a in range(3)]
                            rsq = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
                            cut = self.maxrad[self.type[i]] + self.maxrad[self.type[j]] + self.skin
                            if rsq < cut * cut and rsq < cutmax * cutmax:
                                if (kx, ky, kz) != (0, 0, 0) and j < i:
                                    continue  # keep each periodic pair once: (lower id, image of higher)
                                self.pairs.append([i, j, (kx, ky, kz), xg])

    def ghost_v(self, j, k):
        hr = self.h_rate
        if "ghost_rate_new" in self.wrong:
            hr = self.disp_rate(self.step)[1]
        return [self.v[j][0] + k[1] * hr, self.v[j][1], self.v[j][2]]

    def forward_comm(self):
        xy = self.xy
        if "tilt_current" in self.wrong:
            xy = self.tilt_start + self.disp_rate(self.step)[0]
        for pr in self.pairs:
            i, j, k, _ = pr
            pr[3] = [self.x[j][0] + k[0] * self.L + k[1] * xy, self.x[j][1] + k[1] * self.L,
                     self.x[j][2] + k[2] * self.L]

    def reneighbor(self, setup=False):
        if self.flip_pending is not None:   # FixDeform::pre_exchange
            self.xy = self.flip_pending
            self.set_box()
            for i in range(self.n):          # Domain::remap: x only, velocities untouched
                lam = self.x2lamda(self.x[i])
                if lam[1] < 0.0 or lam[1] >= 1.0:
                    self.flip_y_wraps += 1
                    if "flip_remaps_v" in self.wrong:   # what Lees-Edwards would need
                        self.v[i][0] += self.h_rate if lam[1] < 0.0 else -self.h_rate
                for a in range(3):
                    while lam[a] < 0.0:
                        lam[a] += 1.0
                    while lam[a] >= 1.0:
                        lam[a] -= 1.0
                    lam[a] = max(lam[a], 0.0)
                self.x[i] = self.lamda2x(lam)
            for i in range(self.n):          # irregular migrate in lamda coords
                self.x[i] = self.lamda2x(self.x2lamda(self.x[i]))
            self.flip_pending = None
        if "no_lamda_roundtrip" in self.wrong:
            # same wrap done in box coordinates (mathematically identical, other round-off)
            for i in range(self.n):
                x = self.x[i]
                if x[1] < 0.0:
                    x[1] += self.L; x[0] += self.xy; self.v[i][0] += self.h_rate
                elif x[1] >= self.L:
                    x[1] -= self.L; x[0] -= self.xy; self.v[i][0] -= self.h_rate
                lo_x = self.xy * x[1] / self.L
                if x[0] < lo_x:
                    x[0] += self.L
                elif x[0] >= lo_x + self.L:
                    x[0] -= self.L
                if x[2] < 0.0:
                    x[2] += self.L
                elif x[2] >= self.L:
                    x[2] -= self.L
            lam = [self.x2lamda(x) for x in self.x]
        else:
            lam = [self.x2lamda(x) for x in self.x]
            self.pbc(lam)
            self.x = [self.lamda2x(l) for l in lam]
        self.borders(lam)
        self.xhold = [list(x) for x in self.x]
        self.corners_hold = self.corners()

    def decide(self):
        if self.flip_pending is not None:
            return True
        if "reneighbor_every_step" in self.wrong:
            return True
        c, ch = self.corners(), self.corners_hold
        d1 = d2 = 0.0
        for a, b in zip(c, ch):
            d = math.sqrt(sum((a[q] - b[q]) ** 2 for q in range(3)))
            if d > d1:
                d1 = d
            elif d > d2:
                d2 = d
        delta = 0.5 * (self.skin - (d1 + d2))
        delta = max(delta, 0.0)
        dsq = delta * delta
        for x, xh in zip(self.x, self.xhold):
            if sum((x[q] - xh[q]) ** 2 for q in range(3)) > dsq:
                return True
        return False

    # --- forces
    def forces(self, n):
        f = [[0.0, 0.0, 0.0] for _ in range(self.n)]
        self.ncontact = 0
        self.wxy = 0.0
        for i, j, k, xg in self.pairs:
            d = [self.x[i][a] - xg[a] for a in range(3)]
            rsq = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
            radsum = self.rad[i] + self.rad[j]
            if not rsq < radsum * radsum:
                continue
            self.ncontact += 1
            reff = self.rad[i] * self.rad[j] / radsum
            r = math.sqrt(rsq)
            rinv = 1.0 / r
            delta = radsum - r
            dR = delta * reff
            nx = [rinv * d[0], rinv * d[1], rinv * d[2]]
            vj = self.ghost_v(j, k)
            vi = self.v[i]
            if "dashpot_full_step" in self.wrong:
                vi = [vi[a] + self.dtf / self.m[i] * self.fprev[i][a] for a in range(3)]
                vj = [vj[a] + self.dtf / self.m[j] * self.fprev[j][a] for a in range(3)]
            vr = [vi[a] - vj[a] for a in range(3)]
            vnnr = vr[0] * nx[0] + vr[1] * nx[1] + vr[2] * nx[2]
            kn, eta = self.kn[(self.type[i], self.type[j])], self.eta[(self.type[i], self.type[j])]
            if self.law == "hooke":
                fne = kn * delta
            else:
                fne = kn * math.sqrt(dR) * delta
            fntot = fne + (-eta * vnnr)
            F = [fntot * nx[0], fntot * nx[1], fntot * nx[2]]
            self.wxy += d[0] * F[1]                    # ev_tally_xyz: v[3] = delx*fy
            for a in range(3):
                f[i][a] += F[a]
                f[j][a] -= F[a]
        for i in range(self.n):
            f[i][0] += self.body_force(i, n)
        return f

    # --- observables at output time (compute temp/deform + compute pressure)
    def observables(self):
        hr = self.h_rate
        if "kinetic_lab_frame" in self.wrong:
            hr = 0.0
        if "kinetic_rate_prev" in self.wrong:
            hr = self.disp_rate(self.step - 1)[1] if self.step > 0 else 0.0
        kxy = 0.0
        ksum = 0.0
        for i in range(self.n):
            lam = self.x2lamda(self.x[i])
            vs0 = 0.0 * lam[0] + hr * lam[1] + 0.0 * lam[2] + 0.0
            vt = [self.v[i][0] - vs0, self.v[i][1] - 0.0, self.v[i][2] - 0.0]
            kxy += self.m[i] * vt[0] * vt[1]
            ksum += (vt[0] * vt[0] + vt[1] * vt[1] + vt[2] * vt[2]) * self.m[i]
        vol = self.L * self.L * self.L
        dof = 3.0 * self.n - 3.0
        tfactor = 1.0 / (dof * 1.0)
        t = ksum * tfactor
        return (kxy + self.wxy) * (1.0 / vol) * 1.0, t * 0.5 * dof * 1.0

    # --- integration
    def setup(self):
        if "h_rate_at_setup" in self.wrong:
            self.h_rate = self.disp_rate(0)[1]
        self.dtf = 0.5 * self.dt * 1.0
        self.fprev = [[0.0, 0.0, 0.0] for _ in range(self.n)]
        self.reneighbor(setup=True)
        self.f = self.forces(0)
        self.fprev = self.f

    def run_step(self):
        self.step += 1
        n = self.step
        for i in range(self.n):                      # FixNVE::initial_integrate
            dtfm = self.dtf / self.m[i]
            for a in range(3):
                self.v[i][a] += dtfm * self.f[i][a]
            for a in range(3):
                self.x[i][a] += self.dt * self.v[i][a]
        if self.decide():
            self.reneighbor()
        else:
            self.forward_comm()
        self.fprev = self.f
        self.f = self.forces(n)                      # pair + post_force (addforce)
        for i in range(self.n):                      # FixNVE::final_integrate
            dtfm = self.dtf / self.m[i]
            for a in range(3):
                self.v[i][a] += dtfm * self.f[i][a]
        self.end_of_step(n)

    def end_of_step(self, n):
        """FixDeform::end_of_step: new tilt and h_rate at the END of step n"""
        disp, rate = self.disp_rate(n)
        target = self.tilt_start + disp
        denom = self.L
        current = self.h[5] / self.h[0]
        if "no_tilt_adjust" not in self.wrong:
            while target / denom - current > 0.0:
                target -= denom
            while target / denom - current < 0.0:
                target += denom
            if abs(target / denom - 1.0 - current) < abs(target / denom - current):
                target -= denom
        xprdinv = 1.0 / self.L
        if target * xprdinv < -0.5 or target * xprdinv > 0.5:
            flip = target
            if flip * xprdinv < -0.5:
                flip += self.L
            if flip * xprdinv > 0.5:
                flip -= self.L
            self.flip_pending = flip
        self.xy = target
        self.h_rate = rate
        self.set_box()


# ----------------------------------------------------------------------------- driver
def run_lammps(work, data, params, steps):
    dump = os.path.join(work, "every.dump")
    log = os.path.join(work, "log.lammps")
    args = [os.path.join(REPO, "scripts", "lmp"), "-in", os.path.join(REPO, "lammps_inputs", "in.oscillatory_shear"),
            "-log", log, "-screen", "none", "-nocite",
            "-var", "data", data, "-var", "steps", str(steps), "-var", "thermo_every", "1",
            "-var", "out", os.path.join(work, "trace.txt"),
            "-var", "hook", os.path.join(REPO, "lammps_inputs", "hooks", "every_step_dump.in"),
            "-var", "hook_dump", dump,
            "-var", "coeffs", os.path.join(REPO, "lammps_inputs", "coeffs", f"{params['law']}_4species.in")]
    for k in ("law", "gamma0", "omega", "protocol", "dt", "sllod_force", "skin", "ramp"):
        args += ["-var", k, str(params[k])]
    r = subprocess.run(args, cwd=REPO, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"LAMMPS failed: {r.stderr}\n" + open(log).read()[-3000:])
    return read_dump(dump), read_thermo(log)


def compare(frames, thermo, model):
    worst = {"x": 0.0, "v": 0.0, "f": 0.0, "xy": 0.0}
    first_bad = None
    for step, atoms in frames:
        while model.step < step:
            model.run_step()
        for i in range(model.n):
            a = atoms[i + 1]
            dx = max(abs(a[c] - model.x[i][q]) for q, c in enumerate("xyz"))
            dv = max(abs(a[c] - model.v[i][q]) for q, c in enumerate(("vx", "vy", "vz")))
            df = max(abs(a[c] - model.f[i][q]) for q, c in enumerate(("fx", "fy", "fz")))
            worst["x"] = max(worst["x"], dx)
            worst["v"] = max(worst["v"], dv)
            worst["f"] = max(worst["f"], df)
            if first_bad is None and max(dx, dv, df) > 1e-12:
                first_bad = step
        if step in thermo:
            worst["xy"] = max(worst["xy"], abs(thermo[step]["Xy"] - model.xy))
            pxy, ke = model.observables()
            worst["pxy"] = max(worst.get("pxy", 0.0), abs(thermo[step]["Pxy"] - pxy) / max(abs(pxy), 1e-300))
            worst["ke"] = max(worst.get("ke", 0.0), abs(thermo[step]["KinEng"] - ke) / max(abs(ke), 1e-300))
    return worst, first_bad


def scenario_grains(L, y4=None):
    # g1-g2 touch inside the box, g1-g3 touch only through the y boundary, g4 is free and
    # crosses y = L (its velocity is remapped when it is wrapped at a re-neighbouring)
    u = (0.6, 0.8, 0.0)
    g1 = (1.5, 0.35, 2.0)
    g2 = tuple(g1[a] + 0.99 * u[a] for a in range(3))
    g3img = tuple(g1[a] - 0.84 * u[a] for a in range(3))
    g3 = (g3img[0], g3img[1] + L, g3img[2])
    g4 = (3.0, L - 0.03 if y4 is None else y4, 0.6)
    return [(4, g1, (0.01, 0.0, 0.0)), (4, g2, (-0.01, -0.005, 0.0)), (1, g3, (0.0, 0.0, 0.002)),
            (2, g4, (0.0, 0.05, 0.0))]


SCENARIOS = {
    "cosine_hooke": dict(law="hooke", protocol="cosine", gamma0=0.05, omega=0.5, dt=0.1, steps=60,
                         sllod_force="yes", skin=0.1, ramp="no"),
    "sine_hertz_ramp": dict(law="hertz", protocol="sine", gamma0=0.05, omega=0.5, dt=0.1, steps=60,
                            sllod_force="yes", skin=0.1, ramp="yes"),
    "cosine_flip": dict(law="hooke", protocol="cosine", gamma0=0.4, omega=1.0, dt=0.05, steps=45,
                        sllod_force="no", skin=0.3, ramp="no"),
    # grain 4 crosses y = L during step 38, the step at which the box flip (flagged at the end
    # of step 37, when the tilt passed L/2) is carried out
    "flip_crossing": dict(law="hooke", protocol="cosine", gamma0=0.4, omega=1.0, dt=0.05, steps=45,
                          sllod_force="no", skin=0.3, ramp="no", y4=4.0 - 0.09375),
}
WRONG = ["tilt_current", "ghost_rate_new", "h_rate_at_setup", "remap_v_off", "remap_uses_new_rate",
         "dashpot_full_step", "body_force_prev_time", "flip_remaps_v", "no_lamda_roundtrip",
         "no_tilt_adjust", "kinetic_lab_frame", "kinetic_rate_prev", "reneighbor_every_step"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--keep", help="keep the LAMMPS files in this folder")
    ap.add_argument("--only", help="run only this scenario")
    args = ap.parse_args()
    L = 4.0
    for name, p in SCENARIOS.items():
        if args.only and name != args.only:
            continue
        work = args.keep and os.path.join(args.keep, name) or tempfile.mkdtemp(prefix="steporder_")
        os.makedirs(work, exist_ok=True)
        grains = scenario_grains(L, p.get("y4"))
        data = os.path.join(work, "in.data")
        write_data(data, L, 0.0, grains)
        frames, thermo = run_lammps(work, data, p, p["steps"])
        masses = [frames[0][1][i + 1]["mass"] for i in range(len(grains))]
        law, kn, eta = read_coeffs(os.path.join(REPO, "lammps_inputs", "coeffs", f"{p['law']}_4species.in"))
        print(f"== {name}: {p}")
        print(f"   {'model':24s} {'max|dx|':>10s} {'max|dv|':>10s} {'max|df|':>10s} {'max|dxy|':>10s} {'rel Pxy':>9s} {'rel KE':>9s}  first step > 1e-12")
        for wrong in [()] + [(w,) for w in WRONG]:
            m = Model(L, 0.0, [(t, list(x), list(v)) for t, x, v in grains], masses, law, kn, eta, p, wrong)
            m.setup()
            worst, bad = compare(frames, thermo, m)
            label = "LAMMPS order (spec)" if not wrong else "wrong: " + wrong[0]
            extra = f"   (y-wraps done by a flip: {m.flip_y_wraps})" if not wrong else ""
            print(f"   {label:24s} {worst['x']:10.2e} {worst['v']:10.2e} {worst['f']:10.2e} {worst['xy']:10.2e} "
                  f"{worst['pxy']:9.1e} {worst['ke']:9.1e}  {bad}{extra}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
