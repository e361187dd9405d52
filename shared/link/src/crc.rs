//! CRC-16/ARC as DDCMP uses it: polynomial x^16 + x^15 + x^2 + 1, reflected (0xA001), initial
//! value 0, no final XOR, sent low byte first. The CRC over a whole good block, its two CRC
//! bytes included, is 0.
//!
//! Runs in the control loop: table lookup only, never allocates, never panics.

const fn make_table() -> [u16; 256] {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = i as u16;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xA001
            } else {
                crc >> 1
            };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
}

static TABLE: [u16; 256] = make_table();

/// Continues a CRC-16/ARC over `data` from `crc`.
#[inline]
pub fn update(mut crc: u16, data: &[u8]) -> u16 {
    for &b in data {
        crc = (crc >> 8) ^ TABLE[((crc ^ b as u16) & 0xFF) as usize];
    }
    crc
}

/// CRC-16/ARC of `data` (initial value 0).
#[inline]
pub fn crc16(data: &[u8]) -> u16 {
    update(0, data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_value() {
        assert_eq!(crc16(b"123456789"), 0xBB3D);
    }

    #[test]
    fn block_with_its_crc_is_zero() {
        let mut block = b"123456789".to_vec();
        block.extend_from_slice(&0xBB3Du16.to_le_bytes());
        assert_eq!(crc16(&block), 0);
    }

    #[test]
    fn bitwise_reference_agrees() {
        fn bitwise(data: &[u8]) -> u16 {
            let mut crc = 0u16;
            for &b in data {
                crc ^= b as u16;
                for _ in 0..8 {
                    crc = if crc & 1 != 0 {
                        (crc >> 1) ^ 0xA001
                    } else {
                        crc >> 1
                    };
                }
            }
            crc
        }
        let data: Vec<u8> = (0..=255u8).chain(0..=255u8).rev().collect();
        assert_eq!(crc16(&data), bitwise(&data));
        assert_eq!(update(crc16(&data[..100]), &data[100..]), bitwise(&data));
    }
}
