//! CRC-64 as OpenIGTLink computes it: ECMA-182 polynomial `0x42F0E1EBA9EA3693`, most significant
//! bit first, initial value and final XOR zero.

const POLY: u64 = 0x42F0_E1EB_A9EA_3693;

const TABLE: [u64; 256] = {
    let mut table = [0u64; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u64) << 56;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & (1 << 63) != 0 {
                (crc << 1) ^ POLY
            } else {
                crc << 1
            };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
};

/// The CRC-64 of `bytes`.
///
/// # Example
/// The CRC-64/ECMA-182 check value (the catalogue's `123456789`):
/// ```
/// assert_eq!(steer_igtl::crc64(b"123456789"), 0x6C40_DF5F_0B49_7347);
/// ```
pub fn crc64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0u64, |crc, b| {
        TABLE[(((crc >> 56) as u8) ^ b) as usize] ^ (crc << 8)
    })
}
