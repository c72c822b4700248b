/* FMI 2.0's fmi2CallbackLogger is variadic: the message is a printf format with its
   arguments. It is formatted here and handed to hil_fmi2_log (Rust) as plain text. */
#include <stdarg.h>
#include <stdio.h>

void hil_fmi2_log(void *environment, const char *instance, int status, const char *category,
                  const char *message);

void hil_fmi2_logger(void *environment, const char *instance, int status, const char *category,
                     const char *message, ...) {
    char text[1024];
    va_list arguments;
    va_start(arguments, message);
    vsnprintf(text, sizeof text, message ? message : "", arguments);
    va_end(arguments);
    hil_fmi2_log(environment, instance, status, category, text);
}
