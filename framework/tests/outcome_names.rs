//! `Outcome::name`, `Reason::name` and their `Display` agree with the JSON: the reference is
//! serde's own `rename_all = "snake_case"`, a separate implementation of the same names.

use steer_framework::{Outcome, Reason};

const REASONS: [Reason; 9] = [
    Reason::LineSearchFailed,
    Reason::NoDescent,
    Reason::SingularModel,
    Reason::ModelFailure,
    Reason::NotPositiveDefinite,
    Reason::LostDefiniteness,
    Reason::NonFinite,
    Reason::CollapsedNoise,
    Reason::NoProgress,
];

#[test]
fn every_reason_is_named_as_in_its_json() {
    for reason in REASONS {
        let json = serde_json::to_string(&reason).expect("a unit variant");
        assert_eq!(json, format!("\"{}\"", reason.name()));
        assert_eq!(reason.to_string(), reason.name());
    }
}

#[test]
fn every_outcome_is_named_as_in_its_status() {
    let outcomes = [
        Outcome::Converged,
        Outcome::IterationLimit,
        Outcome::stalled(Reason::NoProgress, "fell"),
        Outcome::diverged(Reason::SingularModel, "Bᵀh = 0", Some(42), Some(11.3)),
    ];
    for outcome in &outcomes {
        let json = serde_json::to_value(outcome).expect("an outcome");
        assert_eq!(json["status"], outcome.name(), "{json}");
        assert!(outcome.to_string().starts_with(outcome.name()));
    }
    assert_eq!(
        outcomes[3].to_string(),
        "diverged (singular_model) at step 42, t = 11.3 s: Bᵀh = 0"
    );
}
