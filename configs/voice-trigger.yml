# The voice trigger (nodes/voice-trigger): which spoken keyword selects which target slot, and
# where the words come from. Env overrides in the dataflow YAML: SOURCE, SOURCE_PATH, DEVICE,
# REALTIME, DEBOUNCE_S (see nodes/voice-trigger/README.md).

# Slot 0 = the object to manipulate, slot 1 = the placement target (`crates/messages`); saying a
# keyword again re-selects that slot. The same words as the simulated scene's script.
#
# threshold: PocketSphinx's keyword threshold. Larger (1e-10, 1, 1e10) = fewer false alarms,
# smaller (1e-20, 1e-30) = catches more. Short single words need small values and false-alarm
# more than longer phrases: prefer two or three words if your setting allows. These two keep
# Debian's ~45 s of test speech free of false alarms; tune them on your own voice with
#   bin/gaze2act voice detect --audio me.wav --keyword handover/1e-20 --keyword place/1e-18
keywords:
  - { phrase: handover, slot: 0, threshold: 1e-20 }
  - { phrase: place, slot: 1, threshold: 1e-18 }

# The same keyword heard again within this many seconds is dropped (one utterance, one trigger).
debounce_s: 1.0

# Acoustic model and dictionary: Debian's US English (package pocketsphinx-en-us) by default.
# model: /usr/share/pocketsphinx/model/en-us/en-us
# dict: /usr/share/pocketsphinx/model/en-us/cmudict-en-us.dict

# Where the words come from (one of):
source:
  kind: microphone        # live speech; ALSA's default capture device
  # device: hw:1,0        # or a name/id from `bin/gaze2act voice devices`
# source: { kind: file, path: recordings/me.wav, realtime: true, exit_at_end: false }
# source: { kind: keyboard, path: /dev/tty }    # "-" = stdin; or a FIFO: mkfifo /tmp/gaze2act-keys
