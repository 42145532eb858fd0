"""Small-vector algebra of the physics kernels: 3-vectors as tuples, rotations as tuples of rows.

Each helper spells out its sums left to right, as the single-loop step before it did, so the split
kernels compute the same bits. ``Ji`` (a symmetric 3x3 matrix) is the 6-tuple (xx, xy, xz, yy, yz, zz).
"""

from __future__ import annotations

from squeeze_onboard.sim.dynamics.jit import jit

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]  # rows
Sym3 = tuple[float, float, float, float, float, float]  # xx, xy, xz, yy, yz, zz


@jit
def rotate(R: Mat3, v: Vec3) -> Vec3:
    """R v."""
    return (R[0][0] * v[0] + R[0][1] * v[1] + R[0][2] * v[2],
            R[1][0] * v[0] + R[1][1] * v[1] + R[1][2] * v[2],
            R[2][0] * v[0] + R[2][1] * v[1] + R[2][2] * v[2])


@jit
def rotate_back(R: Mat3, v: Vec3) -> Vec3:
    """R^T v (a NED vector into the body, for R body -> NED)."""
    return (R[0][0] * v[0] + R[1][0] * v[1] + R[2][0] * v[2],
            R[0][1] * v[0] + R[1][1] * v[1] + R[2][1] * v[2],
            R[0][2] * v[0] + R[1][2] * v[1] + R[2][2] * v[2])


@jit
def transform(o: Vec3, R: Mat3, v: Vec3) -> Vec3:
    """o + R v, summed left to right from o (a body point or velocity in NED)."""
    return (o[0] + R[0][0] * v[0] + R[0][1] * v[1] + R[0][2] * v[2],
            o[1] + R[1][0] * v[0] + R[1][1] * v[1] + R[1][2] * v[2],
            o[2] + R[2][0] * v[0] + R[2][1] * v[1] + R[2][2] * v[2])


@jit
def rotate_xy(R: Mat3, x: float, y: float) -> Vec3:
    """R (x, y, 0): a horizontal body vector in NED."""
    return (R[0][0] * x + R[0][1] * y, R[1][0] * x + R[1][1] * y, R[2][0] * x + R[2][1] * y)


@jit
def cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@jit
def sym_times(S: Sym3, v: Vec3) -> Vec3:
    """S v for a symmetric S."""
    return (S[0] * v[0] + S[1] * v[1] + S[2] * v[2],
            S[1] * v[0] + S[3] * v[1] + S[4] * v[2],
            S[2] * v[0] + S[4] * v[1] + S[5] * v[2])


@jit
def sym_inverse(J: Sym3) -> Sym3:
    """Inverse of a symmetric positive-definite 3x3 matrix by cofactors."""
    Jxx, Jxy, Jxz, Jyy, Jyz, Jzz = J
    i11 = Jyy * Jzz - Jyz * Jyz
    i12 = Jxz * Jyz - Jxy * Jzz
    i13 = Jxy * Jyz - Jxz * Jyy
    i22 = Jxx * Jzz - Jxz * Jxz
    i23 = Jxy * Jxz - Jxx * Jyz
    i33 = Jxx * Jyy - Jxy * Jxy
    inv_det = 1.0 / (Jxx * i11 + Jxy * i12 + Jxz * i13)
    return (i11 * inv_det, i12 * inv_det, i13 * inv_det, i22 * inv_det, i23 * inv_det, i33 * inv_det)
