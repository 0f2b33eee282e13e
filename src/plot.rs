//! `masc sim --svg`: the plan and the flight as a person wants to see them.
pub fn draw(
    _path: &std::path::Path,
    _s: &crate::params::Scenario,
    _run: &crate::sim::SimRun,
) -> Result<(), String> {
    Err("not drawn yet".into())
}
