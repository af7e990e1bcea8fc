/* Minimal Cortex-M4F start: vector table, FPU on, then newlib's _start (rdimon crt0). */
extern void _start(void);
extern unsigned long __stack_top;
void reset_handler(void);
static void hang(void) { for (;;) {} }
__attribute__((section(".vectors"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))&__stack_top, reset_handler, hang, hang, hang, hang, hang, 0, 0, 0, 0,
    hang, hang, 0, hang, hang};
void reset_handler(void)
{
    *(volatile unsigned long *)0xE000ED88 |= 0xFUL << 20;   /* CPACR: CP10, CP11 full access */
    __asm__ volatile("dsb\n isb");
    _start();
    hang();
}
