//! Random perturbation of nodal coordinates (`docs/model.md` §6): each coordinate
//! gets `N(0, 1) * cv * spacing`.

use rand::Rng;

use crate::error::FieldError;
use crate::streams::normal_pair;

/// Largest admissible coordinate CV: beyond a quarter of the spacing, neighbouring nodes may
/// swap and bars invert (`docs/model.md` §6: the field uses 1 to 2.5 %).
pub const MAX_COORDINATE_CV: f64 = 0.25;

/// Adds `N(0,1) * cv * spacing` to every coordinate of `points`, drawing the normals in the
/// order point 0 x, y, z, point 1 x, ... (polar-method pairs,
/// [`crate::streams::fill_standard_normal`]). `cv` in `[0, 0.25]` (0 leaves the points and
/// `rng` untouched), `spacing` finite and positive, points finite; on error nothing is
/// changed.
pub fn perturb_coordinates<R: Rng + ?Sized>(
    points: &mut [[f64; 3]],
    cv: f64,
    spacing: f64,
    rng: &mut R,
) -> Result<(), FieldError> {
    if !(0.0..=MAX_COORDINATE_CV).contains(&cv) {
        return Err(FieldError::invalid(
            "coordinate cv",
            cv,
            format!(
                "a fraction of the spacing in [0, {MAX_COORDINATE_CV}] (typically 0.01 to 0.025)"
            ),
        ));
    }
    if !(spacing.is_finite() && spacing > 0.0) {
        return Err(FieldError::invalid(
            "spacing",
            spacing,
            "a finite positive length".into(),
        ));
    }
    if let Some((index, p)) = points
        .iter()
        .enumerate()
        .find(|(_, p)| !p.iter().all(|x| x.is_finite()))
    {
        return Err(FieldError::NonFinitePoint { index, point: *p });
    }
    if cv == 0.0 {
        return Ok(());
    }
    let sigma = cv * spacing;
    for pair in points.as_flattened_mut().chunks_mut(2) {
        let (a, b) = normal_pair(rng);
        pair[0] += sigma * a;
        if let Some(x) = pair.get_mut(1) {
            *x += sigma * b;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::streams::{Purpose, Streams, fill_standard_normal};

    #[test]
    fn displacements_are_the_documented_normals() {
        let mut pts = vec![[1.0, 2.0, 3.0]; 5];
        let mut rng = Streams::new(8).stream(Purpose::Coordinates);
        perturb_coordinates(&mut pts, 0.02, 0.5, &mut rng).unwrap();
        let mut z = vec![0.0; 15];
        fill_standard_normal(&mut Streams::new(8).stream(Purpose::Coordinates), &mut z);
        for (q, p) in pts.iter().enumerate() {
            for a in 0..3 {
                let want = [1.0, 2.0, 3.0][a] + 0.01 * z[3 * q + a];
                // Tolerance 1e-15: one multiply-add on values of order 1.
                assert!((p[a] - want).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn spread_matches_cv_times_spacing() {
        // 30 000 coordinates: SE of the sample std is sigma / sqrt(2n) = 0.41 % of sigma;
        // tolerance 2 % (about 5 SE).
        let mut pts = vec![[0.0; 3]; 10_000];
        let mut rng = Streams::new(9).stream(Purpose::Coordinates);
        perturb_coordinates(&mut pts, 0.025, 2.0, &mut rng).unwrap();
        let flat = pts.as_flattened();
        let var = flat.iter().map(|x| x * x).sum::<f64>() / flat.len() as f64;
        assert!((var.sqrt() / 0.05 - 1.0).abs() < 0.02, "std {}", var.sqrt());
    }

    #[test]
    fn zero_cv_and_errors() {
        let mut pts = vec![[1.0, 2.0, 3.0]];
        let mut rng = Streams::new(1).stream(Purpose::Coordinates);
        perturb_coordinates(&mut pts, 0.0, 1.0, &mut rng).unwrap();
        assert_eq!(pts, vec![[1.0, 2.0, 3.0]]);
        assert!(perturb_coordinates(&mut pts, -0.01, 1.0, &mut rng).is_err());
        assert!(perturb_coordinates(&mut pts, 0.5, 1.0, &mut rng).is_err());
        assert!(perturb_coordinates(&mut pts, f64::NAN, 1.0, &mut rng).is_err());
        assert!(perturb_coordinates(&mut pts, 0.01, 0.0, &mut rng).is_err());
        let mut bad = vec![[1.0, f64::INFINITY, 0.0]];
        assert!(perturb_coordinates(&mut bad, 0.01, 1.0, &mut rng).is_err());
        assert_eq!(pts, vec![[1.0, 2.0, 3.0]]);
    }
}
