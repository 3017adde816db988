"""The LLC's flashed image on the emulated STM32F103: boot, identity, speed loop, heartbeat,
watchdog. Each test runs the real binary; the plant (motors, encoders, floor) is modelled."""

from __future__ import annotations

import pytest

from tests.elf_support import build_image, client_for


@pytest.fixture(scope="module")
def llc_image():
    return build_image("llc")


@pytest.fixture
def llc(llc_image):
    from kobot.emulator.stm32.boards import ElfLlcBoard
    board = ElfLlcBoard(llc_image, seed=1)
    board.chip.run_for(0.03)
    return board


def drive(board, client, ticks, keep_alive=True, travel=None):
    """Run ``ticks`` control ticks of 20 ms with the tracks moving as the motors do."""
    travel = travel if travel is not None else [0.0, 0.0]
    out = []
    for k in range(ticks):
        vl, vr = board.control_tick(tuple(travel), (255,) * 4)
        travel[0] += vl * 0.02
        travel[1] += vr * 0.02
        out.append((vl, vr))
        if keep_alive and k % 5 == 4:
            client.send_command()  # the last command again: the heartbeat
    return out, travel


def test_boots_to_a_valid_identity_over_i2c(llc):
    from kobot.protocol.client import LlcClient
    from kobot.protocol.generated import llc_map
    client = client_for(llc, LlcClient)
    ident = client.identify()  # checks magic, layout hash and protocol version, with CRC
    assert ident.layout_hash == llc_map.LAYOUT_HASH
    # the image booted on the crystal through the PLL and said so on its debug UART, with the
    # same version the identity block carries
    log = llc.chip.usart[1].text()
    assert f"kobot llc fw {ident.fw_version} reset_cause 1 sysclk_hz 72000000" in log
    assert llc.chip.m.sysclk_hz == 72_000_000
    diag = client.read_diagnostics()
    assert diag.reset_cause == 1  # power-on


def test_speed_loop_follows_a_step(llc):
    from kobot.protocol.client import LlcClient
    client = client_for(llc, LlcClient)
    client.identify()
    client.set_wheel_speeds(0.06, 0.06)
    speeds, travel = drive(llc, client, 40)
    late = speeds[20:]
    for k in range(2):
        mean = sum(s[k] for s in late) / len(late)
        assert abs(mean - 0.06) < 0.006, (k, mean)
    tel = client.read_telemetry()
    assert all(abs(v - 0.06) < 0.012 for v in tel.wheel_speed_m_s)
    # the encoders counted the travel (900 counts per revolution of an 18.25 mm wheel)
    from kobot.emulator.llc_board import COUNTS_PER_M
    assert abs(tel.encoder_counts[0] - travel[0] * COUNTS_PER_M) < 0.05 * travel[0] * COUNTS_PER_M
    # a step down to zero brings the tracks to rest
    client.set_wheel_speeds(0.0, 0.0)
    speeds, _ = drive(llc, client, 25, travel=travel)
    assert all(abs(v) < 0.01 for v in speeds[-1])


def test_heartbeat_stops_the_tracks(llc):
    from kobot.protocol.client import LlcClient
    from kobot.protocol.generated import llc_map
    client = client_for(llc, LlcClient)
    client.identify()
    timeout_s = client.read_config().command_timeout_s
    client.set_wheel_speeds(0.06, 0.06)
    speeds, travel = drive(llc, client, 20)
    assert min(speeds[-1]) > 0.04
    # the Pi goes quiet: within the timeout (+ one cycle) the bridge coasts
    ticks = round(timeout_s / 0.02) + 10
    speeds, _ = drive(llc, client, ticks, keep_alive=False, travel=travel)
    assert llc.duty() == (0.0, 0.0)
    assert all(abs(v) < 0.01 for v in speeds[-1])
    tel = client.read_telemetry()
    assert tel.status & llc_map.Status.CMD_TIMEOUT
    assert tel.active_mode == llc_map.ControlMode.OFF


@pytest.mark.parametrize("lsi_hz", [30_000, 40_000, 60_000])
def test_a_hung_main_loop_is_reset_by_the_iwdg_never_sooner_than_200_ms(llc_image, lsi_hz):
    """The LSI runs anywhere in 30-60 kHz (datasheet): the watchdog's 200 ms (ten control
    cycles) hold at its fastest, and the timeout scales as 1/f_LSI from there."""
    from kobot.emulator.stm32.boards import ElfLlcBoard
    from kobot.protocol.client import LlcClient
    llc = ElfLlcBoard(llc_image, seed=1, lsi_hz=lsi_hz)
    llc.chip.run_for(0.03)
    client = client_for(llc, LlcClient)
    client.identify()
    m = llc.chip.m
    assert m.resets == 1
    # freeze the tick: the SysTick interrupt stops, the main loop sleeps in WFI for ever
    llc.chip.m.scs.st_ctrl &= ~2
    t_hang = llc.time_s
    timeout_s = 0.2 * 60_000 / lsi_hz  # 200 ms at 60 kHz, 400 ms at 30 kHz
    llc.chip.run_for(timeout_s - 0.025)
    assert m.resets == 1
    llc.chip.run_for(0.03)
    assert m.resets == 2 and m.reset_log[-1][1] == "watchdog"
    t_reset = m.reset_log[-1][0] / 576e6
    # the last feed was at most one control cycle (20 ms) before the hang
    assert timeout_s - 0.021 <= t_reset - t_hang <= timeout_s + 0.001
    assert t_reset - t_hang >= 0.2 - 0.021
    llc.chip.run_for(0.05)
    assert client.read_diagnostics().reset_cause == 3  # watchdog
    assert "reset_cause 3" in llc.chip.usart[1].text()


def _supply(board, low: bool) -> None:
    """VDD crosses the PVD threshold (2.9 V): PWR_CSR.PVDO follows, EXTI line 16 sees the edge."""
    board.chip.pwr.pvdo = int(low)
    board.chip.exti.edge(16, rising=low)


def test_a_supply_dip_that_recovers_is_not_reported_as_a_brown_out_later(llc):
    """VDD sags below the PVD threshold and comes back without resetting the MCU; a later pin
    reset is a pin reset (the brown-out marker is cleared when the supply recovers). A dip that
    does end in a reset is still reported as a brown-out."""
    from kobot.protocol.client import LlcClient
    from kobot.protocol.generated import llc_map
    client = client_for(llc, LlcClient)
    client.identify()
    _supply(llc, low=True)
    llc.chip.run_for(0.002)
    _supply(llc, low=False)
    llc.chip.run_for(0.05)
    llc.chip.reset("pin")
    llc.chip.run_for(0.05)
    assert client.read_diagnostics().reset_cause == llc_map.ResetCause.PIN
    _supply(llc, low=True)
    llc.chip.run_for(0.002)
    llc.chip.reset("brown_out")  # the supply went on down: a reset while below the threshold
    llc.chip.run_for(0.05)
    assert client.read_diagnostics().reset_cause == llc_map.ResetCause.BROWN_OUT


def test_a_baud_change_never_cuts_a_frame_of_the_uart_bridge(llc):
    """The Pi queues bytes for the legacy sensor and changes the bridge's baud rate while they
    go out at 9600 Bd: the image waits for the frame on the wire (TC) before it touches UE and
    BRR, so every byte leaves whole and in order."""
    from kobot.protocol.client import LlcClient
    from kobot.protocol.generated import llc_map
    client = client_for(llc, LlcClient)
    client.identify()
    usart2 = llc.chip.usart[2]
    data = bytes(range(0x41, 0x41 + 32))
    client.uart_write(data)
    llc.chip.run_for(0.004)  # a few frames on the wire
    assert 0 < len(usart2.sent) < len(data)
    brr_before = usart2.brr
    client.configure(uart_baud=llc_map.UartBaud.B19200)
    llc.chip.run_for(0.06)
    assert usart2.brr != brr_before  # the new rate was applied
    assert usart2.cut_frames == []
    assert bytes(usart2.sent) == data


def test_floor_sensors_read_the_intensity_through_adc_and_dma(llc):
    from kobot.protocol.client import LlcClient
    client = client_for(llc, LlcClient)
    client.identify()
    for intensity in ((255, 255, 255, 255), (0, 0, 0, 0), (128, 64, 200, 10)):
        for _ in range(10):  # 200 ms: the image averages the DMA ring over its cycle
            llc.control_tick((0.0, 0.0), intensity)
        tel = client.read_telemetry()
        # the calibration registers' reset values span the sensor response (400 white, 3600
        # black), so the image's calibrated reading gives the intensity back
        assert all(abs(a - b) <= 3 for a, b in zip(tel.floor_intensity, intensity)), tel
    assert llc.chip.dma1.transfers > 1000  # the ring really was filled by DMA1 channel 1


def test_floor_adc_noise_is_the_seeds_normal_draws_batch_after_batch(llc_image):
    """The floor sensors' ADC noise (drawn ahead in blocks) is, value for value, what numpy's
    normal(0, sigma, n) gives call after call from the board's seed: across the ends of the
    blocks and through a noise burst that changes sigma, so a seed gives the same floor
    readings as it always did."""
    import numpy as np

    from kobot.emulator.stm32.boards import ElfLlcBoard
    board = ElfLlcBoard(llc_image, seed=7)
    adc = board.chip.adc1
    reference = np.random.Generator(np.random.PCG64(7))
    for n, sigma in ((95, 8.0), (96, 8.0), (4000, 8.0), (11, 160.0), (300, 160.0), (95, 8.0)):
        adc.noise_counts = sigma
        assert np.array_equal(adc._noise(n), reference.normal(0.0, sigma, n))


def _run_llc(image, seed, fast_hook):
    from kobot.emulator.stm32.boards import ElfLlcBoard
    from kobot.protocol.client import LlcClient
    board = ElfLlcBoard(image, seed=seed, fast_hook=fast_hook)
    board.chip.run_for(0.03)
    client = client_for(board, LlcClient)
    client.set_wheel_speeds(0.05, -0.03)
    drive(board, client, 15)
    return board.chip.m.icount, board.chip.m.t, client.read_telemetry()


def test_runs_are_deterministic_and_the_c_and_python_clocks_agree(llc_image):
    a = _run_llc(llc_image, 9, True)
    assert _run_llc(llc_image, 9, True) == a
    assert _run_llc(llc_image, 9, False) == a  # the Python block hook counts the same
    assert _run_llc(llc_image, 10, True)[2].floor_raw != a[2].floor_raw  # the seed matters


def test_a_crystal_that_stops_is_caught_by_the_clock_security_system(llc):
    """The HSE fails while the image runs on it through the PLL: the clock security system
    (RM0008 7.2.7) switches SYSCLK to the HSI and raises the NMI; the image's handler clears CSSF
    and restarts, and the boot, finding no crystal, comes up on the HSI PLL and says so."""
    from kobot.protocol.client import LlcClient
    from kobot.protocol.generated import llc_map
    client = client_for(llc, LlcClient)
    client.identify()
    m = llc.chip.m
    assert m.sysclk_hz == 72_000_000 and m.resets == 1
    assert llc.chip.rcc.cr & (1 << 19)  # CSSON: the boot armed the clock security system
    llc.chip.rcc.fail_hse()
    assert m.sysclk_hz == 8_000_000  # the hardware's own switch to the HSI
    llc.chip.run_for(0.05)
    assert m.resets == 2 and m.reset_log[-1][1] == "software"  # NMI_Handler's restart
    assert not m.level[2]  # CSSF cleared: the NMI no longer held
    assert m.sysclk_hz == 64_000_000  # HSI / 2 x 16
    diag = client.read_diagnostics()
    assert diag.reset_cause == llc_map.ResetCause.SOFTWARE
    assert diag.clock_source == llc_map.ClockSource.HSI_PLL
    assert "reset_cause 4 sysclk_hz 64000000 HSE FAILED" in llc.chip.usart[1].text()
    # the bus and the speed loop still work on the internal clock
    client.set_wheel_speeds(0.06, 0.06)
    speeds, _ = drive(llc, client, 30)
    assert all(abs(sum(s[k] for s in speeds[15:]) / 15 - 0.06) < 0.006 for k in range(2))


def test_a_board_without_a_crystal_says_so_in_full_on_its_debug_uart(llc_image):
    from kobot.emulator.stm32.boards import ElfLlcBoard
    board = ElfLlcBoard(llc_image, seed=1, hse_hz=None)
    board.chip.run_for(0.1)  # the HSE start-up timeout, the HSI PLL, the banner at 115200 Bd
    assert board.chip.m.sysclk_hz == 64_000_000
    assert "sysclk_hz 64000000 HSE FAILED: on HSI\r\n" in board.chip.usart[1].text()
