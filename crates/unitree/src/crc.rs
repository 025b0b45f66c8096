//! Unitree's message CRC: the C-struct image of a message, less its trailing `crc` word, read
//! as little-endian 32-bit words and fed most significant byte first through CRC-32 with
//! polynomial 0x04C11DB7, initial value 0xFFFFFFFF, no reflection and no final XOR — which is
//! CRC-32/MPEG-2 over each word's big-endian bytes.

const MPEG2: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_MPEG_2);

/// The CRC of a C-struct image whose last 4 bytes are the `crc` field (excluded).
///
/// `image.len()` must be a multiple of 4 (C structs of 4-byte members are).
pub fn unitree_crc(image: &[u8]) -> u32 {
    debug_assert!(
        image.len().is_multiple_of(4),
        "C-struct images are whole words"
    );
    let words = image.len() / 4 - 1;
    let mut digest = MPEG2.digest();
    for word in image.chunks_exact(4).take(words) {
        let value = u32::from_le_bytes([word[0], word[1], word[2], word[3]]);
        digest.update(&value.to_be_bytes());
    }
    digest.finalize()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mpeg2_check_value_and_word_order() {
        // CRC-32/MPEG-2's catalogue check value.
        assert_eq!(MPEG2.checksum(b"123456789"), 0x0376_E6E7);
        // One word 0x04030201 is fed as bytes 04 03 02 01; the trailing word is the crc slot.
        let image = [1u8, 2, 3, 4, 0xaa, 0xbb, 0xcc, 0xdd];
        assert_eq!(unitree_crc(&image), MPEG2.checksum(&[4, 3, 2, 1]));
    }
}
