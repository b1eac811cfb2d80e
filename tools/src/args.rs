//! Checks of command-line values that clap's types do not cover.

/// A parser for a duration option in seconds: a finite number in `lo..=hi`. An out-of-range value
/// is refused with the limits (clap adds the option and the value), never clamped.
pub fn seconds(
    lo: f64,
    hi: f64,
) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |text| {
        let v: f64 = text
            .trim()
            .parse()
            .map_err(|_| format!("not a number of seconds; must be between {lo} and {hi} s"))?;
        if v.is_finite() && (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(format!("must be between {lo} and {hi} s"))
        }
    }
}

/// The live-view options of `hubo read` and `hubo stability`: one definition, so they read and
/// check the same everywhere.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct Live {
    /// Keep refreshing until interrupted.
    #[arg(long, short)]
    pub watch: bool,
    /// Refresh interval for --watch, s.
    #[arg(long, default_value_t = 0.2, value_name = "S", value_parser = seconds(0.01, 60.0))]
    pub interval: f64,
    /// JSON instead of a table (one object per line with --watch).
    #[arg(long)]
    pub json: bool,
}

#[cfg(test)]
mod tests {
    use super::seconds;

    #[test]
    fn seconds_are_checked_not_clamped() {
        let p = seconds(0.01, 60.0);
        assert_eq!(p("2"), Ok(2.0));
        assert_eq!(p("0.01"), Ok(0.01));
        assert_eq!(p("61"), Err("must be between 0.01 and 60 s".into()));
        assert_eq!(p("0"), Err("must be between 0.01 and 60 s".into()));
        assert!(p("NaN").is_err() && p("inf").is_err());
        assert!(p("soon").unwrap_err().contains("not a number"));
    }
}
