"""The STM32F103C8 as a whole: the core (machine.py) with its peripherals at their RM0008
addresses (section 3.3, table 3)."""

from __future__ import annotations

from kobot.emulator.stm32 import clock_tree
from kobot.emulator.stm32 import system as S
from kobot.emulator.stm32.gpio import GpioPort
from kobot.emulator.stm32.image import FirmwareImage
from kobot.emulator.stm32.machine import Machine


class Stm32F103:
    def __init__(self, image: FirmwareImage, hse_hz: int | None = 8_000_000,
                 lsi_hz: int = 40_000, fast_hook: bool = True, cycle_model: bool = True,
                 clock_checks: bool = True) -> None:
        self.m = m = Machine(image, fast_hook=fast_hook, cycle_model=cycle_model)
        m.chip = self
        #: refuse a clock tree outside the part's limits (clock_tree.py) when the image sets it
        self.clock_checks = clock_checks
        watch = {k: (offs, self.check_clock_tree) for k, offs in clock_tree.WATCHED.items()}
        self.rcc = rcc = S.Rcc(m, hse_hz=hse_hz)
        m.map(0x4002_1000, 0x400, rcc, after_write=watch["rcc"])
        self.flash_if = S.FlashIf(m)
        m.map(0x4002_2000, 0x400, self.flash_if, after_write=watch["flash_if"])
        self.pwr = S.Pwr(m, rcc)
        m.map(0x4000_7000, 0x400, self.pwr)
        self.exti = S.Exti(m)
        m.map(0x4001_0400, 0x400, self.exti)
        self.afio = S.Afio(m, rcc)
        m.map(0x4001_0000, 0x400, self.afio)
        self.iwdg = S.Iwdg(m, lsi_hz=lsi_hz)
        m.map(0x4000_3000, 0x400, self.iwdg)
        self.gpio = {}
        for k, name in enumerate("ABCD"):
            port = GpioPort(m, rcc, name, 2 + k)
            self.gpio[name] = port
            m.map(0x4001_0800 + 0x400 * k, 0x400, port)
        from kobot.emulator.stm32.adc import Adc, Dma
        from kobot.emulator.stm32.i2c import I2c
        from kobot.emulator.stm32.tim import Timer
        from kobot.emulator.stm32.usart import Usart
        self.dma1 = Dma(m, rcc)
        m.map(0x4002_0000, 0x400, self.dma1)
        self.adc1 = Adc(m, rcc, self.dma1)
        m.map(0x4001_2400, 0x400, self.adc1, after_write=watch["adc1"])
        self.tim = {
            1: Timer(m, rcc, 1, ("apb2enr", 11), advanced=True, irq_up=25, irq_cc=27),
            2: Timer(m, rcc, 2, ("apb1enr", 0), irq_up=28),
            3: Timer(m, rcc, 3, ("apb1enr", 1), irq_up=29),
            4: Timer(m, rcc, 4, ("apb1enr", 2), irq_up=30),
        }
        for n, base in ((1, 0x4001_2C00), (2, 0x4000_0000), (3, 0x4000_0400), (4, 0x4000_0800)):
            m.map(base, 0x400, self.tim[n])
        rcc.resettable[("apb2rstr", 11)] = self.tim[1]
        for n in (2, 3, 4):
            rcc.resettable[("apb1rstr", n - 2)] = self.tim[n]
        self.tim[3].trigger_sources = {1: self.tim[2]}  # TIM3 ITR1 = TIM2 TRGO (RM0008 t.86)
        self.tim[2].trigger_sources = {2: self.tim[3]}
        self.tim[4].trigger_sources = {1: self.tim[2], 2: self.tim[3]}
        self.i2c = {
            1: I2c(m, rcc, 1, ("apb1enr", 21), self.gpio["B"], scl=6, sda=7, irq_ev=31, irq_er=32),
            2: I2c(m, rcc, 2, ("apb1enr", 22), self.gpio["B"], scl=10, sda=11, irq_ev=33,
                   irq_er=34),
        }
        m.map(0x4000_5400, 0x400, self.i2c[1], after_write=watch["i2c"])
        m.map(0x4000_5800, 0x400, self.i2c[2], after_write=watch["i2c"])
        rcc.resettable[("apb1rstr", 21)] = self.i2c[1]
        rcc.resettable[("apb1rstr", 22)] = self.i2c[2]
        self.usart = {
            1: Usart(m, rcc, 1, ("apb2enr", 14), irq=37, apb=2),
            2: Usart(m, rcc, 2, ("apb1enr", 17), irq=38, apb=1),
            3: Usart(m, rcc, 3, ("apb1enr", 18), irq=39, apb=1),
        }
        m.map(0x4001_3800, 0x400, self.usart[1])
        m.map(0x4000_4400, 0x400, self.usart[2])
        m.map(0x4000_4800, 0x400, self.usart[3])
        # PA8 is TIM1_CH1, PA11 TIM1_CH4; TIM2 CH1-4 on PA0-3, TIM3 CH1-2 on PA6/7, CH3-4 PB0/1
        self.gpio["A"].af[8] = self.tim[1]
        self.gpio["A"].af[11] = self.tim[1]
        self.tim[1].pins = {0: ("A", 8), 3: ("A", 11)}
        self.tim[2].pins = {0: ("A", 0), 1: ("A", 1), 2: ("A", 2), 3: ("A", 3)}
        self.tim[3].pins = {0: ("A", 6), 1: ("A", 7), 2: ("B", 0), 3: ("B", 1)}
        for t in self.tim.values():
            t.gpio = self.gpio
        self.reset("power_on")

    def reset(self, cause: str = "power_on") -> None:
        self.m.reset(cause)

    _clock_key = None

    def check_clock_tree(self) -> None:
        """Raise clock_tree.ClockTreeError if the clocks the image set break a limit (checked
        again only when something it depends on changed: I2C CR1 is written all the time)."""
        if not self.clock_checks:
            return
        rcc, i1, i2 = self.rcc, self.i2c[1], self.i2c[2]
        key = (rcc.cfgr, rcc.hse_hz, rcc.apb1enr, rcc.apb2enr, self.flash_if.acr,
               self.adc1.cr2 & 1, i1._cr1 & 1, i1.cr2 & 0x3F, i1.ccr & 0x8000, i2._cr1 & 1,
               i2.cr2 & 0x3F, i2.ccr & 0x8000)
        if key != self._clock_key:
            clock_tree.check(self)
            self._clock_key = key

    def run_for(self, seconds: float) -> None:
        self.m.run_for(seconds)

    @property
    def time_s(self) -> float:
        return self.m.time_s
