//! VTK's quantised normals (`vtkSphericalDirectionEncoder`'s codes of central-difference
//! gradients) and the per-code diffuse and specular shading tables.

use super::*;

/// `vtkSphericalDirectionEncoder::GetEncodedDirection`.
pub fn encode_normal(n: [f32; 3]) -> u16 {
    if n == [0.0; 3] {
        return ZERO_NORMAL;
    }
    let mut theta = ((n[1] as f64).atan2(n[0] as f64).to_degrees()) as f32;
    let phi = ((n[2] as f64).clamp(-1.0, 1.0).asin().to_degrees()) as f32;
    if theta < 0.0 {
        theta += 360.0;
    }
    if theta >= 360.0 {
        theta -= 360.0;
    }
    let phi = phi + 90.0;
    let lo = ((theta as f64 * 255.0 / 359.0 + 0.5) as i32).clamp(0, 255);
    let hi = ((phi as f64 * 254.0 / 180.0 + 0.5) as i32).clamp(0, 254);
    (lo + hi * 256) as u16
}

/// `InitializeDecodedGradientTable`: the unit normal of every code (row 255: zero).
pub fn decode_table() -> Vec<[f32; 3]> {
    let mut t = Vec::with_capacity(65536);
    for j in 0..256 {
        let phi = (-89.5f32 + j as f32 * (179.0f32 / 254.0)) as f64;
        for i in 0..256 {
            if j == 255 {
                t.push([0.0; 3]);
                continue;
            }
            let theta = (i as f32 * (359.0f32 / 255.0)) as f64;
            let (p, th) = (phi.to_radians(), theta.to_radians());
            t.push([
                (p.cos() * th.cos()) as f32,
                (p.cos() * th.sin()) as f32,
                p.sin() as f32,
            ]);
        }
    }
    t
}

/// Encoded normals per voxel, as VTK's mapper computes them with one thread: small
/// integer types by un-doubled one-sided differences at the borders, all others in float
/// with doubled one-sided differences and retries at distance 2 and 3.
pub(super) fn normals<T: Voxel>(
    data: &[T],
    dims: [usize; 3],
    spacing: DVec3,
    range: (f64, f64),
) -> Vec<u16> {
    let avg = (spacing.x + spacing.y + spacing.z) / 3.0;
    let aspect = [
        spacing.x * 2.0 / avg,
        spacing.y * 2.0 / avg,
        spacing.z * 2.0 / avg,
    ];
    let [nx, ny, nz] = dims;
    let at = |x: usize, y: usize, z: usize| data[x + nx * (y + ny * z)];
    let cs1c = matches!(T::TYPE, ScalarType::U8 | ScalarType::U16 | ScalarType::I16);
    let tolerance = (0.00001 * (range.1 - range.0)) as f32;
    let slice = |z: usize| -> Vec<u16> {
        let mut out = Vec::with_capacity(nx * ny);
        for y in 0..ny {
            for x in 0..nx {
                let mut n = [0f32; 3];
                if cs1c {
                    let v = |x: usize, y: usize, z: usize| at(x, y, z).to_f64() as i64;
                    let d = [
                        v(x.saturating_sub(1), y, z) - v((x + 1).min(nx - 1), y, z),
                        v(x, y.saturating_sub(1), z) - v(x, (y + 1).min(ny - 1), z),
                        v(x, y, z.saturating_sub(1)) - v(x, y, (z + 1).min(nz - 1)),
                    ];
                    for a in 0..3 {
                        n[a] = (d[a] as f32 as f64 / aspect[a]) as f32;
                    }
                    let t = ((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) as f64).sqrt() as f32;
                    if t > 0.0 {
                        n = n.map(|c| c / t);
                    } else {
                        n = [0.0; 3];
                    }
                } else {
                    let v = |x: usize, y: usize, z: usize| {
                        at(x.min(nx - 1), y.min(ny - 1), z.min(nz - 1)).to_f32()
                    };
                    for d in 1..=3usize {
                        let p = [x, y, z];
                        for a in 0..3 {
                            let step = |k: isize| {
                                let mut q = p;
                                q[a] = (p[a] as isize + k).max(0) as usize;
                                v(q[0], q[1], q[2])
                            };
                            let here = v(x, y, z);
                            let di = d as isize;
                            n[a] = if p[a] < d {
                                2.0 * (here - step(di))
                            } else if p[a] >= dims[a] - d {
                                2.0 * (step(-di) - here)
                            } else {
                                step(-di) - step(di)
                            };
                            n[a] = (n[a] as f64 / (d as f64 * aspect[a])) as f32;
                        }
                        let t = ((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) as f64).sqrt() as f32;
                        if t > tolerance {
                            n = n.map(|c| c / t);
                            break;
                        }
                        n = [0.0; 3];
                    }
                }
                out.push(encode_normal(n));
            }
        }
        out
    };
    (0..nz)
        .into_par_iter()
        .map(slice)
        .collect::<Vec<_>>()
        .concat()
}

/// Diffuse and specular 15-bit tables per normal code (`BuildShadingTable`, all lights
/// directional, light ambient colour 0 so the ambient coefficient drops out).
#[derive(Clone, Debug)]
pub struct ShadeTables {
    pub diffuse: Vec<[u16; 3]>,
    pub specular: Vec<[u16; 3]>,
}

impl ShadeTables {
    /// `lights`: unit direction toward each light and its colour times intensity;
    /// `view`: the unit view direction (camera -> focal point).
    pub fn new(
        decoded: &[[f32; 3]],
        lights: &[(DVec3, DVec3)],
        view: DVec3,
        shading: &crate::render::shade::Shading,
    ) -> ShadeTables {
        let (kd, ks, power) = (
            shading.diffuse as f64,
            shading.specular as f64,
            shading.specular_power as f64,
        );
        let mut diffuse = Vec::with_capacity(decoded.len());
        let mut specular = Vec::with_capacity(decoded.len());
        for n in decoded {
            let mut d = [0f32; 3];
            let mut s = [0f32; 3];
            if *n != [0.0; 3] {
                let n = DVec3::new(n[0] as f64, n[1] as f64, n[2] as f64);
                for &(l, color) in lights {
                    let h = (l - view).normalize_or_zero();
                    let (mut ndl, mut ndh) = (n.dot(l), n.dot(h));
                    if shading.two_sided && n.dot(view) > 0.0 {
                        ndl = -ndl;
                        ndh = -ndh;
                    }
                    if ndl > 0.0 {
                        for k in 0..3 {
                            d[k] += (kd * ndl * color[k]) as f32;
                        }
                        if ndh > 0.001 {
                            let sv = ks * ndh.powf(power);
                            for k in 0..3 {
                                s[k] += (sv * color[k]) as f32;
                            }
                        }
                    }
                }
            }
            diffuse.push(d.map(|v| quantise(v as f64)));
            specular.push(s.map(|v| quantise(v as f64)));
        }
        ShadeTables { diffuse, specular }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_encoding_round_trips_within_the_quantisation() {
        let decoded = decode_table();
        assert_eq!(encode_normal([0.0; 3]), ZERO_NORMAL);
        assert_eq!(decoded[ZERO_NORMAL as usize], [0.0; 3]);
        for n in [
            [1.0f32, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.6, -0.8, 0.0],
            [0.48, 0.6, -0.64],
        ] {
            let d = decoded[encode_normal(n) as usize];
            let dot = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
            assert!(dot > 0.9995, "{n:?} -> {d:?}");
        }
    }
}
