//! The few PocketSphinx / SphinxBase calls the spotter needs, and the only `unsafe` code of the
//! crate.
//!
//! Declarations follow Debian's 0.8+5prealpha headers (`/usr/include/pocketsphinx/
//! {pocketsphinx,ps_search}.h`, `/usr/include/x86_64-linux-gnu/sphinxbase/{cmd_ln,err,
//! ckd_alloc,prim_type}.h`), whose signatures differ from the older ones the crates.io bindings
//! target (`ps_seg_iter` without a score argument, `ps_set_kws`, `ps_set_search`). SphinxBase's
//! `int32`/`int16` are C `int`/`short` there.
//!
//! [`Decoder`] owns one `ps_decoder_t`. It is neither `Send` nor `Sync`: PocketSphinx makes no
//! promise about using a decoder from another thread than the one that made it, so a thread that
//! wants one creates its own.
#![allow(unsafe_code)]

use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::marker::PhantomData;
use std::path::Path;
use std::ptr::NonNull;
use std::sync::Once;

#[repr(C)]
struct PsDecoder {
    _opaque: [u8; 0],
}
#[repr(C)]
struct CmdLn {
    _opaque: [u8; 0],
}
#[repr(C)]
struct ArgDef {
    _opaque: [u8; 0],
}
#[repr(C)]
struct PsSeg {
    _opaque: [u8; 0],
}
/// C `FILE`, only ever passed as NULL.
#[repr(C)]
struct CFile {
    _opaque: [u8; 0],
}

#[link(name = "pocketsphinx")]
unsafe extern "C" {
    fn ps_args() -> *const ArgDef;
    fn ps_init(config: *mut CmdLn) -> *mut PsDecoder;
    fn ps_free(ps: *mut PsDecoder) -> c_int;
    fn ps_lookup_word(ps: *mut PsDecoder, word: *const c_char) -> *mut c_char;
    fn ps_set_kws(ps: *mut PsDecoder, name: *const c_char, keyfile: *const c_char) -> c_int;
    fn ps_set_search(ps: *mut PsDecoder, name: *const c_char) -> c_int;
    fn ps_start_stream(ps: *mut PsDecoder) -> c_int;
    fn ps_start_utt(ps: *mut PsDecoder) -> c_int;
    fn ps_process_raw(
        ps: *mut PsDecoder,
        data: *const i16,
        n_samples: usize,
        no_search: c_int,
        full_utt: c_int,
    ) -> c_int;
    fn ps_end_utt(ps: *mut PsDecoder) -> c_int;
    fn ps_seg_iter(ps: *mut PsDecoder) -> *mut PsSeg;
    fn ps_seg_next(seg: *mut PsSeg) -> *mut PsSeg;
    fn ps_seg_word(seg: *mut PsSeg) -> *const c_char;
    fn ps_seg_frames(seg: *mut PsSeg, out_sf: *mut c_int, out_ef: *mut c_int);
}

#[link(name = "sphinxbase")]
unsafe extern "C" {
    fn cmd_ln_parse_r(
        inout: *mut CmdLn,
        defn: *const ArgDef,
        argc: c_int,
        argv: *mut *mut c_char,
        strict: c_int,
    ) -> *mut CmdLn;
    fn cmd_ln_free_r(cmdln: *mut CmdLn) -> c_int;
    fn err_set_logfp(stream: *mut CFile);
    fn ckd_free(ptr: *mut c_void);
}

/// Turns SphinxBase's logging off for the whole process, once.
///
/// PocketSphinx prints its configuration, model loading and per-utterance statistics to stderr;
/// callers get errors from return codes instead. `-logfn /dev/null` would do the same per decoder,
/// but it swaps (and `fclose`s) the *process-wide* log file on every `ps_init`, which races with
/// a decoder logging on another thread; disabling the log callback once does not.
fn silence_logging() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // SAFETY: NULL is documented to disable logging; it only sets SphinxBase's global
        // callback pointer, and `Once` makes this the only call, before any decoder exists.
        unsafe { err_set_logfp(std::ptr::null_mut()) }
    });
}

fn c_string(what: &str, value: &str) -> Result<CString, String> {
    CString::new(value).map_err(|_| format!("{what} {value:?} contains a NUL byte"))
}

fn c_path(what: &str, path: &Path) -> Result<CString, String> {
    let text = path
        .to_str()
        .ok_or_else(|| format!("{what} `{}` is not valid UTF-8", path.display()))?;
    c_string(what, text)
}

/// A keyword-spotting segment: the phrase and its first and last frame in the utterance.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Segment {
    pub word: String,
    pub start_frame: i32,
    pub end_frame: i32,
}

/// One PocketSphinx decoder (owned; freed on drop).
pub(crate) struct Decoder {
    ps: NonNull<PsDecoder>,
    /// Keeps `Decoder` !Send and !Sync (see the module docs).
    _not_send: PhantomData<*mut ()>,
}

impl Decoder {
    /// Parses `args` (`-name value` pairs, as on PocketSphinx's command line) and creates a
    /// decoder. The error is a sentence without PocketSphinx's own log (which is silenced):
    /// callers check paths beforehand so that this rarely is the only clue.
    pub fn new(args: &[(&str, &str)]) -> Result<Self, String> {
        silence_logging();
        let owned: Vec<CString> = args
            .iter()
            .flat_map(|(k, v)| [c_string("option", k), c_string("option value", v)])
            .collect::<Result<_, _>>()?;
        let mut argv: Vec<*mut c_char> = owned.iter().map(|s| s.as_ptr().cast_mut()).collect();
        let argc =
            c_int::try_from(argv.len()).map_err(|_| "too many decoder options".to_owned())?;
        // SAFETY: `argv` holds `argc` valid NUL-terminated strings that outlive the call
        // (`owned`); cmd_ln_parse_r copies what it keeps and does not write through argv.
        // `ps_args()` is PocketSphinx's static option table.
        let config =
            unsafe { cmd_ln_parse_r(std::ptr::null_mut(), ps_args(), argc, argv.as_mut_ptr(), 1) };
        if config.is_null() {
            return Err(format!(
                "PocketSphinx rejected the decoder options {args:?}"
            ));
        }
        // SAFETY: `config` is a valid configuration from cmd_ln_parse_r. ps_init takes its own
        // reference (documented: "if you are not going to use it elsewhere, you can free it"),
        // so ours is released right after, whether or not ps_init succeeded.
        let ps = unsafe {
            let ps = ps_init(config);
            cmd_ln_free_r(config);
            ps
        };
        let ps = NonNull::new(ps).ok_or_else(|| {
            "PocketSphinx could not load the acoustic model or dictionary \
             (check that they match: en-us model with an en-us dictionary)"
                .to_owned()
        })?;
        Ok(Self {
            ps,
            _not_send: PhantomData,
        })
    }

    /// Whether the dictionary has a pronunciation for `word`.
    pub fn has_word(&mut self, word: &str) -> bool {
        let Ok(word) = CString::new(word) else {
            return false;
        };
        // SAFETY: valid decoder and NUL-terminated word. The result is NULL or a string
        // allocated with SphinxBase's allocator, which the caller frees with ckd_free.
        unsafe {
            let phones = ps_lookup_word(self.ps.as_ptr(), word.as_ptr());
            if phones.is_null() {
                false
            } else {
                ckd_free(phones.cast());
                true
            }
        }
    }

    /// Adds a keyword search named `name` from a kws file (`phrase /threshold/` per line) and
    /// makes it the active search.
    pub fn set_kws_search(&mut self, name: &str, kws_file: &Path) -> Result<(), String> {
        let name_c = c_string("search name", name)?;
        let file_c = c_path("keyword file", kws_file)?;
        // SAFETY: valid decoder and NUL-terminated strings; PocketSphinx reads the file during
        // the call and copies the name.
        let added = unsafe { ps_set_kws(self.ps.as_ptr(), name_c.as_ptr(), file_c.as_ptr()) };
        if added < 0 {
            return Err(format!(
                "PocketSphinx rejected the keyword list `{}`",
                kws_file.display()
            ));
        }
        // SAFETY: as above; the search `name` now exists.
        let set = unsafe { ps_set_search(self.ps.as_ptr(), name_c.as_ptr()) };
        if set < 0 {
            return Err(format!(
                "PocketSphinx could not activate the search `{name}`"
            ));
        }
        Ok(())
    }

    /// Starts an utterance whose segment frames count from its own first sample.
    ///
    /// `ps_seg_frames` adds the acoustic model's *stream* offset (frames since the last
    /// `ps_start_stream`) to every segment; restarting the stream with each utterance keeps
    /// frames relative to the utterance, which the caller places on its own timeline.
    pub fn start_utt(&mut self) -> Result<(), String> {
        // SAFETY: valid decoder with an active search; starting a stream only resets the
        // front end's frame counter and voice-activity state.
        let r = unsafe {
            ps_start_stream(self.ps.as_ptr());
            ps_start_utt(self.ps.as_ptr())
        };
        match r {
            r if r < 0 => Err("PocketSphinx could not start an utterance".to_owned()),
            _ => Ok(()),
        }
    }

    pub fn end_utt(&mut self) -> Result<(), String> {
        // SAFETY: valid decoder; ending an utterance that was not started returns an error code.
        match unsafe { ps_end_utt(self.ps.as_ptr()) } {
            r if r < 0 => Err("PocketSphinx could not end the utterance".to_owned()),
            _ => Ok(()),
        }
    }

    /// Feeds 16 kHz mono samples to the running utterance.
    pub fn process_raw(&mut self, samples: &[i16]) -> Result<(), String> {
        if samples.is_empty() {
            return Ok(());
        }
        // SAFETY: `samples` is a valid slice of `len` i16 (SphinxBase's int16) that PocketSphinx
        // only reads during the call.
        let r = unsafe { ps_process_raw(self.ps.as_ptr(), samples.as_ptr(), samples.len(), 0, 0) };
        if r < 0 {
            return Err("PocketSphinx failed to process audio".to_owned());
        }
        Ok(())
    }

    /// The segments of the current hypothesis; for a keyword search, one per detection so far
    /// (frames relative to the utterance start).
    pub fn segments(&mut self) -> Vec<Segment> {
        let mut out = Vec::new();
        // SAFETY: valid decoder. The iterator is walked to its end, where ps_seg_next frees it
        // and returns NULL; the word string is copied before the next step invalidates it.
        unsafe {
            let mut seg = ps_seg_iter(self.ps.as_ptr());
            while !seg.is_null() {
                let word = ps_seg_word(seg);
                let (mut sf, mut ef): (c_int, c_int) = (0, 0);
                ps_seg_frames(seg, &mut sf, &mut ef);
                if !word.is_null() {
                    out.push(Segment {
                        // The keyword search reports its phrase with a trailing space.
                        word: CStr::from_ptr(word).to_string_lossy().trim().to_owned(),
                        start_frame: sf,
                        end_frame: ef,
                    });
                }
                seg = ps_seg_next(seg);
            }
        }
        out
    }
}

impl Drop for Decoder {
    fn drop(&mut self) {
        // SAFETY: we own the only reference (never retained elsewhere); it is not used after.
        unsafe {
            ps_free(self.ps.as_ptr());
        }
    }
}
