//! Signed values on the command line: `--gaze -0.39,0.19,0.3` and `--default-depth -1` parse as
//! values, not as unknown flags. Half of all gaze directions have a negative angle, so every
//! option of every verb gets the same rule, set once here rather than per argument:
//! - any option that takes a value accepts a negative number (`-0.5`, `-3`);
//! - an option whose value is a comma-separated tuple (its `value_name` has a comma, e.g.
//!   `U,V`, `YAW,PITCH,DEPTH`) accepts any value starting with `-`.
//!
//! Range checks stay where they are: a value that parses but makes no sense (a negative rate)
//! is refused by the verb with its own message.

use clap::{Arg, Command, CommandFactory, FromArgMatches};

/// The command tree of `P` with the rule above applied to every verb.
pub fn command<P: CommandFactory>() -> Command {
    signed(P::command())
}

/// Parses the process arguments (exits with clap's usage message on an error, as `parse` does).
pub fn parse<P: CommandFactory + FromArgMatches>() -> P {
    let mut cmd = command::<P>();
    let matches = cmd.get_matches_mut();
    P::from_arg_matches(&matches).unwrap_or_else(|e| e.format(&mut cmd).exit())
}

fn signed(cmd: Command) -> Command {
    cmd.mut_args(signed_arg).mut_subcommands(signed)
}

fn signed_arg(arg: Arg) -> Arg {
    if !arg.get_action().takes_values() || arg.is_positional() {
        return arg;
    }
    let tuple = arg
        .get_value_names()
        .is_some_and(|names| names.iter().any(|n| n.contains(',')));
    arg.allow_negative_numbers(true).allow_hyphen_values(tuple)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Cli;

    fn parses(args: &[&str]) -> Result<(), String> {
        let argv = std::iter::once("gaze2act").chain(args.iter().copied());
        command::<Cli>()
            .try_get_matches_from(argv)
            .map(|_| ())
            .map_err(|e| e.to_string())
    }

    #[test]
    fn negative_gaze_angles_and_numbers_parse_as_values() {
        for line in [
            "aria project --calib c.json --gaze -0.39,0.19,0.3",
            "aria project --calib c.json --gaze 0.1,-0.2,",
            "aria project --calib c.json --gaze=0.1,0.2,1 --default-depth -1",
            "ground --ego e.png --gaze -5,3 --robot r.png --out-json o.json",
            "render --image r.png --mask m.png --point -1,2 --out p.png",
            "g1 play chunks.json --rate -5",
            "voice detect --audio a.wav --keyword go --debounce -0.5",
        ] {
            let args: Vec<&str> = line.split_whitespace().collect();
            if let Err(e) = parses(&args) {
                panic!("`gaze2act {line}`: {e}");
            }
        }
    }

    #[test]
    fn unknown_flags_are_still_errors() {
        let err =
            parses(&["aria", "project", "--calib", "c.json", "--bogus"]).expect_err("unknown");
        assert!(err.contains("--bogus"), "{err}");
    }

    /// The rule holds for every option of every verb, present and future.
    #[test]
    fn every_option_of_every_verb_takes_signed_values() {
        fn walk(cmd: &Command, path: &str, bad: &mut Vec<String>) {
            for arg in cmd.get_arguments() {
                if !arg.get_action().takes_values() || arg.is_positional() {
                    continue;
                }
                let tuple = arg
                    .get_value_names()
                    .is_some_and(|n| n.iter().any(|n| n.contains(',')));
                if !arg.is_allow_negative_numbers_set()
                    || (tuple && !arg.is_allow_hyphen_values_set())
                {
                    bad.push(format!("{path} --{}", arg.get_id()));
                }
            }
            for sub in cmd.get_subcommands() {
                walk(sub, &format!("{path} {}", sub.get_name()), bad);
            }
        }
        let mut bad = Vec::new();
        walk(&command::<Cli>(), "gaze2act", &mut bad);
        assert!(bad.is_empty(), "options refusing signed values: {bad:?}");
        // And the raw derive, without the rule, would refuse the gaze tuple.
        let raw = Cli::command().try_get_matches_from([
            "gaze2act",
            "aria",
            "project",
            "--calib",
            "c.json",
            "--gaze",
            "-0.39,0.19,0.3",
        ]);
        assert!(raw.is_err());
    }
}
