//! Links Debian's PocketSphinx and SphinxBase (found with pkg-config), or stops the build with
//! what to install.

fn main() {
    for (name, package) in [
        ("pocketsphinx", "libpocketsphinx-dev"),
        ("sphinxbase", "libsphinxbase-dev"),
    ] {
        if let Err(e) = pkg_config::Config::new().probe(name) {
            eprintln!(
                "gaze2act-voice needs the `{name}` library ({e}).\n\
                 Install Debian's {package} (and pocketsphinx-en-us for the model): \
                 run ./scripts/setup.sh, or `apt-get install {package}`."
            );
            std::process::exit(1);
        }
    }
}
