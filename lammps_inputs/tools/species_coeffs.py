#!/usr/bin/env python3
"""Write the species/contact include file that lammps_inputs/in.oscillatory_shear reads
with `-var coeffs FILE`.

For every species I (LAMMPS type I, diameter d_I) it writes
    set type I diameter d_I
    set type I density  rho_I,  rho_I = 1.0 / (PI / 6.0 * d_I * d_I * d_I)   (mass 1)
and for every type pair I <= J one explicit pair_coeff line
    hooke:  pair_coeff I J hooke k eta damping velocity tangential linear_nohistory 0 0
    hertz:  pair_coeff I J hertz k/sqrt(R_IJ) eta damping velocity tangential linear_nohistory 0 0
with R_IJ = r_I * r_J / (r_I + r_J), r = 0.5 * d (the radius exactly as LAMMPS stores it),
so that LAMMPS' Hertz force k_n * sqrt(R_IJ * delta) * delta equals k * delta^(3/2).
Numbers are printed with 17 significant digits (%.17g), which round-trips every double.
The Rust exporter must evaluate the same expressions in the same order.

usage: species_coeffs.py hooke|hertz [--k K] [--eta ETA] [--diameters 0.7 0.8 0.9 1.0]
"""
import argparse
import math
import sys


def g17(x: float) -> str:
    return "%.17g" % x


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("law", choices=["hooke", "hertz"])
    ap.add_argument("--k", type=float, default=1.0)
    ap.add_argument("--eta", type=float, default=1.0)
    ap.add_argument("--diameters", type=float, nargs="+", default=[0.7, 0.8, 0.9, 1.0])
    a = ap.parse_args()
    d = a.diameters
    out = sys.stdout
    out.write(f"# granshear species and contact coefficients for LAMMPS (include file)\n")
    out.write(f"# law = {a.law}, k = {g17(a.k)}, eta = {g17(a.eta)}, types 1..{len(d)} = diameters "
              + " ".join(repr(x) for x in d) + "\n")
    out.write("# written by lammps_inputs/tools/species_coeffs.py; formulas in docs/lammps.md\n")
    out.write("# Eq. Fel: f_el = k delta^Delta; Eq. Fdis: f_dis = -eta v_n; frictionless (no tangential force)\n")
    out.write("pair_style granular\n")
    for i, di in enumerate(d, start=1):
        rho = 1.0 / (math.pi / 6.0 * di * di * di)
        out.write(f"set type {i} diameter {g17(di)}\n")
        out.write(f"set type {i} density {g17(rho)}\n")
    for i in range(len(d)):
        for j in range(i, len(d)):
            ri, rj = 0.5 * d[i], 0.5 * d[j]
            if a.law == "hooke":
                kn = a.k
            else:
                reff = ri * rj / (ri + rj)
                kn = a.k / math.sqrt(reff)
            out.write(f"pair_coeff {i + 1} {j + 1} {a.law} {g17(kn)} {g17(a.eta)} damping velocity "
                      f"tangential linear_nohistory 0 0\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
