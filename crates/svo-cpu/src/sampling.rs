//! Sampling and scattering helpers: orthonormal bases, hemisphere and sphere samples, Fresnel.

use crate::rng::Pcg32;
use glam::Vec3;
use std::f32::consts::PI;

/// An orthonormal basis around unit `n`, without normalisation or branches on the axis
/// (Duff et al. 2017, "Building an Orthonormal Basis, Revisited", fixing Frisvad 2012).
#[inline]
pub fn basis(n: Vec3) -> (Vec3, Vec3) {
    let sign = 1f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x), Vec3::new(b, sign + n.y * n.y * a, -n.y))
}

/// A cosine-weighted direction on the hemisphere around unit `n` (pdf `cos θ / π`).
#[inline]
pub fn cosine_hemisphere(n: Vec3, rng: &mut Pcg32) -> Vec3 {
    let (u1, u2) = (rng.next_f32(), rng.next_f32());
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let (t, b) = basis(n);
    t * (r * phi.cos()) + b * (r * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt()
}

/// A uniform point in the unit ball.
#[inline]
pub fn in_unit_ball(rng: &mut Pcg32) -> Vec3 {
    loop {
        let p = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 2.0 - 1.0;
        if p.length_squared() <= 1.0 {
            return p;
        }
    }
}

/// Mirror reflection of `d` about the plane with normal `n` (either orientation).
#[inline]
pub fn reflect(d: Vec3, n: Vec3) -> Vec3 {
    d - n * (2.0 * d.dot(n))
}

/// Refraction of unit `d` through a surface with unit normal `n` facing against it (`d·n < 0`),
/// `eta` = n_from / n_to; `None` on total internal reflection.
#[inline]
pub fn refract(d: Vec3, n: Vec3, eta: f32) -> Option<Vec3> {
    let cos_i = -d.dot(n);
    let sin2_t = eta * eta * (1.0 - cos_i * cos_i);
    if sin2_t > 1.0 {
        return None;
    }
    Some(d * eta + n * (eta * cos_i - (1.0 - sin2_t).sqrt()))
}

/// Unpolarised Fresnel reflectance of a dielectric interface, from index `n_from` to `n_to`,
/// at incidence cosine `cos_i` (1 on total internal reflection).
pub fn fresnel(cos_i: f32, n_from: f32, n_to: f32) -> f32 {
    let cos_i = cos_i.clamp(0.0, 1.0);
    let eta = n_from / n_to;
    let sin2_t = eta * eta * (1.0 - cos_i * cos_i);
    if sin2_t >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let rs = (n_from * cos_i - n_to * cos_t) / (n_from * cos_i + n_to * cos_t);
    let rp = (n_from * cos_t - n_to * cos_i) / (n_from * cos_t + n_to * cos_i);
    0.5 * (rs * rs + rp * rp)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bases_are_orthonormal() {
        let mut r = Pcg32::for_sample(0, 0, 0);
        for n in [Vec3::X, -Vec3::Y, Vec3::Z, -Vec3::Z, Vec3::new(0.3, -0.5, 0.81).normalize()] {
            let (t, b) = basis(n);
            for (a, c) in [(t, b), (t, n), (b, n)] {
                assert!(a.dot(c).abs() < 1e-5);
            }
            assert!((t.length() - 1.0).abs() < 1e-5 && (b.length() - 1.0).abs() < 1e-5);
            // Cosine sampling stays in the hemisphere and averages cos θ = 2/3.
            let m: f32 = (0..20_000).map(|_| cosine_hemisphere(n, &mut r).dot(n)).sum::<f32>() / 20_000.0;
            assert!((m - 2.0 / 3.0).abs() < 0.01, "{m}");
        }
    }

    #[test]
    fn fresnel_limits() {
        // Normal incidence on glass: ((1.5 - 1) / (1.5 + 1))^2 = 0.04.
        assert!((fresnel(1.0, 1.0, 1.5) - 0.04).abs() < 1e-6);
        assert!((fresnel(0.0, 1.0, 1.5) - 1.0).abs() < 1e-6, "grazing incidence reflects all");
        // Past the critical angle inside glass: total internal reflection.
        assert_eq!(fresnel(0.5, 1.5, 1.0), 1.0);
        assert!(refract(Vec3::new(0.866, -0.5, 0.0), Vec3::Y, 1.5).is_none());
        let t = refract(Vec3::new(0.6, -0.8, 0.0), Vec3::Y, 1.0 / 1.5).unwrap();
        assert!((t.length() - 1.0).abs() < 1e-5 && (t.x - 0.4).abs() < 1e-5, "Snell: sin t = sin i / 1.5");
    }
}
