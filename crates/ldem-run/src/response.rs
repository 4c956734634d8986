//! The one list of a run's response measures: the name each has in files (the paper's symbols,
//! `summary.json`'s keys), its unit, what it holds, how it is made dimensionless, and its value
//! in a run's [`Responses`]. Summaries, studies and the scale law all take their columns from
//! here.

use ldem_core::experiment::Responses;

/// What a response measures, for the scale law's dimensionless form.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// A stress \[Pa\]: over `E eps_p`.
    Stress,
    /// A strain \[-\]: over `eps_p`.
    Strain,
    /// An energy \[J\]: over `E eps_p^2 V`.
    Energy,
    /// A force \[N\].
    Force,
    /// A length \[m\].
    Length,
    /// A ratio \[-\].
    Ratio,
    /// A number of bars.
    Count,
}

/// A response measure of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Response {
    /// Nominal stress when the first bar reached its peak strain (the paper's sigma_f).
    SigmaF,
    /// Peak nominal stress (the paper's sigma_r; `sigma_n` of the other tests).
    SigmaR,
    /// The specimen's nominal strain at the peak stress (the paper's eps_r).
    EpsR,
    /// The specimen's nominal strain at failure (the paper's eps_max).
    EpsMax,
    /// Largest elastic energy.
    EnergyElasticMax,
    /// Largest kinetic energy.
    EnergyKineticMax,
    /// Largest fracture (damage) energy.
    EnergyFractureMax,
    /// Fracture energy at the end.
    EnergyFractureFinal,
    /// Peak load.
    PeakLoad,
    /// Driving displacement at the peak load.
    DisplacementAtPeak,
    /// Kinetic energy over the external work at the peak load.
    KineticRatioAtPeak,
    /// Bars damaged at the end.
    DamagedBars,
    /// Bars broken at the end.
    BrokenBars,
}

impl Response {
    /// Every response, in the order of files.
    pub const ALL: [Response; 13] = [
        Response::SigmaF,
        Response::SigmaR,
        Response::EpsR,
        Response::EpsMax,
        Response::EnergyElasticMax,
        Response::EnergyKineticMax,
        Response::EnergyFractureMax,
        Response::EnergyFractureFinal,
        Response::PeakLoad,
        Response::DisplacementAtPeak,
        Response::KineticRatioAtPeak,
        Response::DamagedBars,
        Response::BrokenBars,
    ];

    /// The name in files (`summary.json`, CSV columns).
    pub fn key(self) -> &'static str {
        match self {
            Response::SigmaF => "sigma_f",
            Response::SigmaR => "sigma_r",
            Response::EpsR => "eps_r",
            Response::EpsMax => "eps_max",
            Response::EnergyElasticMax => "energy_elastic_max",
            Response::EnergyKineticMax => "energy_kinetic_max",
            Response::EnergyFractureMax => "energy_fracture_max",
            Response::EnergyFractureFinal => "energy_fracture_final",
            Response::PeakLoad => "peak_load",
            Response::DisplacementAtPeak => "displacement_at_peak",
            Response::KineticRatioAtPeak => "kinetic_ratio_at_peak",
            Response::DamagedBars => "damaged_bars",
            Response::BrokenBars => "broken_bars",
        }
    }

    /// The response with this file name.
    pub fn from_key(key: &str) -> Option<Response> {
        Response::ALL.into_iter().find(|r| r.key() == key)
    }

    /// What it holds, in words.
    pub fn describe(self) -> &'static str {
        match self {
            Response::SigmaF => "nominal stress when the first bar reached its peak strain",
            Response::SigmaR => "peak nominal stress",
            Response::EpsR => "the specimen's nominal strain at the peak stress",
            Response::EpsMax => "the specimen's nominal strain at failure",
            Response::EnergyElasticMax => "largest elastic energy",
            Response::EnergyKineticMax => "largest kinetic energy",
            Response::EnergyFractureMax => "largest fracture energy",
            Response::EnergyFractureFinal => "fracture energy at the end",
            Response::PeakLoad => "peak load",
            Response::DisplacementAtPeak => "driving displacement at the peak load",
            Response::KineticRatioAtPeak => "kinetic energy over external work at the peak load",
            Response::DamagedBars => "bars damaged at the end",
            Response::BrokenBars => "bars broken at the end",
        }
    }

    /// What it measures.
    pub fn kind(self) -> Kind {
        match self {
            Response::SigmaF | Response::SigmaR => Kind::Stress,
            Response::EpsR | Response::EpsMax => Kind::Strain,
            Response::EnergyElasticMax
            | Response::EnergyKineticMax
            | Response::EnergyFractureMax
            | Response::EnergyFractureFinal => Kind::Energy,
            Response::PeakLoad => Kind::Force,
            Response::DisplacementAtPeak => Kind::Length,
            Response::KineticRatioAtPeak => Kind::Ratio,
            Response::DamagedBars | Response::BrokenBars => Kind::Count,
        }
    }

    /// Its SI unit ("-" for none).
    pub fn unit(self) -> &'static str {
        match self.kind() {
            Kind::Stress => "Pa",
            Kind::Strain | Kind::Ratio | Kind::Count => "-",
            Kind::Energy => "J",
            Kind::Force => "N",
            Kind::Length => "m",
        }
    }

    /// Whether it is a count (written as an integer).
    pub fn is_count(self) -> bool {
        self.kind() == Kind::Count
    }

    /// Its value in a run's responses.
    pub fn of(self, r: &Responses) -> f64 {
        match self {
            Response::SigmaF => r.stress_first_damage,
            Response::SigmaR => r.peak_stress,
            Response::EpsR => r.strain_at_peak,
            Response::EpsMax => r.strain_at_end,
            Response::EnergyElasticMax => r.energy_elastic_max,
            Response::EnergyKineticMax => r.energy_kinetic_max,
            Response::EnergyFractureMax => r.energy_fracture_max,
            Response::EnergyFractureFinal => r.energy_fracture_final,
            Response::PeakLoad => r.peak_load,
            Response::DisplacementAtPeak => r.displacement_at_peak,
            Response::KineticRatioAtPeak => r.kinetic_ratio_at_peak,
            Response::DamagedBars => r.damaged_bars as f64,
            Response::BrokenBars => r.broken_bars as f64,
        }
    }

    /// Its value formatted for a file: counts as integers, the rest in Rust's shortest
    /// round-trip form.
    pub fn format(self, value: f64) -> String {
        if self.is_count() && value.is_finite() && value >= 0.0 {
            format!("{}", value.round() as u64)
        } else {
            format!("{value:e}")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_unique_and_round_trip() {
        for r in Response::ALL {
            assert_eq!(Response::from_key(r.key()), Some(r));
        }
        let mut keys: Vec<_> = Response::ALL.iter().map(|r| r.key()).collect();
        keys.sort();
        keys.dedup();
        assert_eq!(keys.len(), Response::ALL.len());
    }

    #[test]
    fn values_come_from_their_own_field() {
        // Every field a distinct value: a response that read another field would differ.
        let r = Responses {
            stress_first_damage: 1.0,
            peak_stress: 2.0,
            strain_at_peak: 3.0,
            strain_at_end: 4.0,
            energy_elastic_max: 5.0,
            energy_kinetic_max: 6.0,
            energy_fracture_max: 7.0,
            energy_fracture_final: 8.0,
            energy_residual_max: 0.5,
            steps: 99,
            damaged_bars: 12,
            broken_bars: 13,
            peak_load: 9.0,
            displacement_at_peak: 10.0,
            kinetic_ratio_at_peak: 11.0,
        };
        let v: Vec<f64> = Response::ALL.iter().map(|x| x.of(&r)).collect();
        assert_eq!(
            v,
            [
                1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 13.0
            ]
        );
        assert_eq!(Response::BrokenBars.format(225.0), "225");
        assert_eq!(Response::SigmaR.format(2.5e6), "2.5e6");
    }
}
